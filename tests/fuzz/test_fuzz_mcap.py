"""Seeded mutation fuzzing of the MCAP reader: byte flips, truncation, length fields, CRCs, lane-map JSON, boxes.

A good log sits beside the mutated victim log in every case and must build exactly as in the clean run; the victim
must end in an allowed outcome (see ``source_harness``): never a traceback, a hang or a memory blow-up.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from source_harness import ALLOWED, run_fuzz, summarize

CASES = 300


@pytest.mark.slow
def test_mcap_fuzz_cases_end_in_allowed_outcomes() -> None:
    results = run_fuzz("mcap", CASES, seed=0)
    counts = summarize(results)
    bad = [r for r in results if r["outcome"] not in ALLOWED]
    assert not bad, f"{counts}; first failures: {bad[:3]}"
    assert len(results) == CASES
    assert counts.get("skipped", 0) > 0 and counts.get("identical", 0) > 0
