"""Project-wide checks: ruff and mypy are clean, goalnet_data never imports torch, the CLIs start."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run(*cmd: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=600)


@pytest.mark.skipif(shutil.which("ruff") is None, reason="ruff not installed (pip install -e .[dev])")
def test_ruff_clean() -> None:
    out = run("ruff", "check", ".")
    assert out.returncode == 0, out.stdout + out.stderr


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("mypy") is None, reason="mypy not installed (pip install -e .[dev])")
def test_mypy_strict_clean() -> None:
    out = run(sys.executable, "-m", "mypy")
    assert out.returncode == 0, out.stdout + out.stderr


def test_goalnet_data_imports_without_torch() -> None:
    code = (
        "import importlib, pkgutil, sys, goalnet_data\n"
        "for m in pkgutil.walk_packages(goalnet_data.__path__, 'goalnet_data.'):\n"
        "    importlib.import_module(m.name)\n"
        "bad = sorted(k for k in sys.modules if k == 'torch' or k.startswith('torch.'))\n"
        "assert not bad, bad\n"
        "print('ok')\n"
    )
    out = run(sys.executable, "-c", code)
    assert out.returncode == 0 and out.stdout.strip().endswith("ok"), out.stdout + out.stderr


def test_cli_entry_points_start() -> None:
    out = run(sys.executable, "-m", "goalnet_data.cli", "--version")
    assert out.returncode == 0 and "goalnet-data" in out.stdout
    from goalnet_model.cli import train_main

    assert train_main([]) == 2  # not available yet: says so instead of pretending
