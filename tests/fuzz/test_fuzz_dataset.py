"""The dataset fuzzer in the suite: >= 300 seeded cases, only allowed outcomes (``fuzz_dataset.py`` explains them).

``GOALNET_FUZZ_CASES`` sets the case count (``GOALNET_FUZZ_CASES=5000`` is the documented longer run; or run
``python tests/fuzz/fuzz_dataset.py --cases 5000`` directly).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent


def _run(cases: int, *extra: str) -> tuple[subprocess.CompletedProcess[str], dict[str, object]]:
    proc = subprocess.run(
        [sys.executable, str(HERE / "fuzz_dataset.py"), "--cases", str(cases), "--memory-mb", "4096", *extra],
        capture_output=True,
        text=True,
        timeout=max(300, cases),  # a hang is caught per case; this bounds the whole run
        cwd=HERE.parents[1],
    )
    assert proc.stdout.strip(), proc.stderr[-3000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    print(json.dumps(report, indent=1))
    return proc, report


@pytest.mark.slow
def test_fuzz_manifests_and_shards() -> None:
    cases = int(os.environ.get("GOALNET_FUZZ_CASES", "300"))
    proc, report = _run(cases, "--seed", "0")
    assert isinstance(report["outcomes"], dict) and isinstance(report["cases"], int)
    assert report["cases"] == cases and sum(report["outcomes"].values()) == cases
    assert set(report["outcomes"]) <= {"identical", "typed_error"}, report["failures"]
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert report["outcomes"].get("typed_error", 0) > cases // 2  # the mutations do reach the checks


@pytest.mark.slow
def test_fuzz_unverified_reads_never_crash() -> None:
    """With --no-verify other data may come back, but never a traceback, a hang or a memory blow-up."""
    cases = int(os.environ.get("GOALNET_FUZZ_CASES", "300")) // 2
    proc, report = _run(cases, "--seed", "1", "--no-verify")
    assert isinstance(report["outcomes"], dict)
    assert set(report["outcomes"]) <= {"identical", "typed_error", "different_unverified"}, report["failures"]
    assert proc.returncode == 0, proc.stderr[-3000:]
