"""Seeded mutation fuzzing of the nuScenes reader: tables and the map expansion of a two-scene dataroot.

Every case must end in an allowed outcome (identical, a scene skipped with a one-line reason, rows that changed
with the input and passed the row check, or a one-line typed error): never a traceback, a hang or a memory blow-up
(the worker runs under an address-space cap). See ``source_harness`` for the outcomes and the longer run.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from source_harness import ALLOWED, run_fuzz, summarize

CASES = 400


@pytest.mark.slow
def test_nuscenes_fuzz_cases_end_in_allowed_outcomes() -> None:
    results = run_fuzz("nuscenes", CASES, seed=0)
    counts = summarize(results)
    bad = [r for r in results if r["outcome"] not in ALLOWED]
    assert not bad, f"{counts}; first failures: {bad[:3]}"
    assert len(results) == CASES
    # the fuzzer reaches both the refusals and the scenes that still build
    assert counts.get("error", 0) > 0 and counts.get("skipped", 0) > 0 and counts.get("identical", 0) > 0
