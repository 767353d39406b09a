"""Whole builds with the compiled kernels and with the numpy fallback (GOALNET_NO_EXT=1): byte-identical shards."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from goalnet_data import _ext

ROOT = Path(__file__).resolve().parents[2]


def _build(out: Path, workers: int, no_ext: bool) -> list[str]:
    env = dict(os.environ, GOALNET_NO_EXT="1" if no_ext else "0")
    code = (
        "from goalnet_data.cli import main; from goalnet_data import _ext; print(_ext.backend());"
        f"raise SystemExit(main(['build', '--source', 'nuscenes', '--out', {str(out)!r}, '--workers', "
        f"'{workers}', '--quiet']))"
    )
    res = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300, check=False
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.split()[0] == ("numpy" if no_ext or _ext.kernels() is None else "c")
    shards = json.loads((out / "manifest.json").read_text())["shards"]
    assert shards
    return [s["sha256"] for s in shards]


@pytest.mark.slow
def test_embedded_build_is_byte_identical_with_and_without_the_kernels(tmp_path: Path) -> None:
    if _ext.kernels() is None:
        pytest.skip("the C extension is not built (python setup.py build_ext --inplace)")
    fallback = _build(tmp_path / "numpy", 1, no_ext=True)
    assert _build(tmp_path / "c1", 1, no_ext=False) == fallback
    assert _build(tmp_path / "c2", 2, no_ext=False) == fallback
