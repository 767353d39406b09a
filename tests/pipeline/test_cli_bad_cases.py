"""Every CLI over a table of bad cases: a non-zero exit, one error line, no traceback, nothing created.

goalnet-data build / inspect / validate / render, goalnet-train and goalnet-eval. Most cases run in-process
(an escaping exception would fail the test just as a traceback would); two run the real entry points in a
subprocess to show what a user sees.
"""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
import torch
from dataset_tamper import CASES, tampered_copy

from goalnet_data.cli import main as data_main
from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import BuildOptions, PipelineConfig
from goalnet_data.testing import ToySource
from goalnet_model.cli import eval_main, train_main

SMALL = PipelineConfig(build=BuildOptions(shard_max_rows=150, record_batch_rows=32))
ROOT = Path(__file__).resolve().parents[2]
READ_CASES = [c for c in CASES if c.name != "fifo-outside"]  # the FIFO case is covered by tests/shards


@pytest.fixture(scope="module")
def clean(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cli-bad") / "ds"
    build_dataset(ToySource(3), out, SMALL)
    return out


@pytest.fixture(scope="module")
def run(clean: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cli-run") / "cv"
    assert train_main(["--shards", str(clean), "--out", str(out), "--model", "cv", "--quiet", "--device", "cpu"]) == 0
    return out


def _one_error(capsys: pytest.CaptureFixture[str], prog: str) -> str:
    cap = capsys.readouterr()
    text = cap.out + cap.err
    assert "Traceback" not in text
    errors = [line for line in cap.err.splitlines() if line.startswith(f"{prog}: error:")]
    assert len(errors) == 1, cap.err
    return errors[0]


@pytest.mark.parametrize("case", READ_CASES, ids=[c.name for c in READ_CASES])
def test_readers_refuse_tampered_datasets(
    clean: Path, run: Path, tmp_path: Path, case: object, capsys: pytest.CaptureFixture[str]
) -> None:
    ds = str(tampered_copy(clean, tmp_path / "ds", case))  # type: ignore[arg-type]
    png = tmp_path / "r.png"
    commands: list[tuple[str, Callable[[list[str]], int], list[str]]] = [
        ("goalnet-data", data_main, ["inspect", ds]),
        ("goalnet-data", data_main, ["render", ds, "--sample", "toy-0-s8", "--out", str(png)]),
        ("goalnet-train", train_main, ["--shards", ds, "--out", str(tmp_path / "run"), "--model", "cv", "--quiet"]),
        (
            "goalnet-eval",
            eval_main,
            ["--checkpoint", str(run), "--shards", ds, "--quiet", "--out", str(tmp_path / "m")],
        ),
    ]
    for prog, fn, argv in commands:
        assert fn(argv) == 1, (prog, argv)
        line = _one_error(capsys, prog)
        assert case.mentions in line, line  # type: ignore[attr-defined]
    assert not (tmp_path / "run").exists() and not png.exists() and not (tmp_path / "m").exists()
    assert data_main(["validate", ds]) == 1
    cap = capsys.readouterr()
    assert "Traceback" not in cap.out + cap.err and case.mentions in cap.out  # type: ignore[attr-defined]


def _pickled_checkpoint(run: Path, dest: Path) -> Path:
    """A checkpoint whose weights file holds a pickled object (the sidecar's hash updated to match)."""
    import hashlib
    import shutil

    shutil.copytree(run, dest)
    torch.save({"model": {}, "evil": Path("/")}, dest / "checkpoint.pt")  # a class a weights-only load refuses
    side = json.loads((dest / "checkpoint.json").read_text())
    side["weights"]["sha256"] = "sha256:" + hashlib.sha256((dest / "checkpoint.pt").read_bytes()).hexdigest()
    (dest / "checkpoint.json").write_text(json.dumps(side))
    return dest


def test_a_table_of_bad_arguments(clean: Path, run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    foreign = tmp_path / "foreign"
    (foreign / "shards").mkdir(parents=True)
    (foreign / "shards" / "notes.txt").write_text("mine")
    empty = tmp_path / "empty"
    build_dataset(ToySource(1, broken=(0,)), empty, SMALL, allow_empty=True)
    bad_sidecar = tmp_path / "bad-sidecar"
    bad_sidecar.mkdir()
    (bad_sidecar / "checkpoint.json").write_text("[" * 5000)
    evil = _pickled_checkpoint(run, tmp_path / "evil")
    s = str(clean)
    table: list[tuple[str, Callable[[list[str]], int], list[str], str]] = [
        ("goalnet-data", data_main, ["build", "--source", "nuscenes", "--out", str(a_file)], "not a directory"),
        ("goalnet-data", data_main, ["build", "--source", "nuscenes", "--out", str(foreign)], "notes.txt"),
        ("goalnet-data", data_main, ["inspect", str(tmp_path / "nope")], "no manifest"),
        ("goalnet-data", data_main, ["inspect", str(a_file)], "no manifest"),
        ("goalnet-data", data_main, ["render", s, "--sample", "toy-0-s8", "--out", str(tmp_path)], "directory"),
        # its folder is a file
        ("goalnet-data", data_main, ["render", s, "--sample", "x", "--out", str(a_file / "x.png")], "not a directory"),
        ("goalnet-train", train_main, ["--shards", s, "--out", str(a_file), "--model", "cv", "--quiet"], "not a dir"),
        ("goalnet-train", train_main, ["--shards", str(empty), "--out", str(tmp_path / "r1"), "--quiet"], "no train"),
        ("goalnet-train", train_main, ["--shards", str(tmp_path / "nope"), "--out", str(tmp_path / "r2")], "manifest"),
        ("goalnet-eval", eval_main, ["--checkpoint", str(evil), "--shards", s, "--quiet"], "weights-only"),
        ("goalnet-eval", eval_main, ["--checkpoint", str(bad_sidecar), "--shards", s, "--quiet"], "not valid JSON"),
        ("goalnet-eval", eval_main, ["--checkpoint", str(run), "--shards", s, "--out", str(tmp_path)], "directory"),
        ("goalnet-eval", eval_main, ["--checkpoint", str(run), "--shards", s, "--render", str(a_file)], "directory"),
    ]
    for prog, fn, argv, mentions in table:
        assert fn(argv) == 1, argv
        line = _one_error(capsys, prog)
        assert mentions in line, (argv, line)
    assert not (tmp_path / "r1").exists() and not (tmp_path / "r2").exists()
    assert a_file.read_text() == "x" and (foreign / "shards" / "notes.txt").read_text() == "mine"


@pytest.mark.slow
def test_real_entry_points_print_one_line(clean: Path, run: Path, tmp_path: Path) -> None:
    flipped = tampered_copy(clean, tmp_path / "ds", next(c for c in CASES if c.name == "bit-flip-middle"))
    evil = _pickled_checkpoint(run, tmp_path / "evil")
    for code, mentions in (
        (f"train_main(['--shards', {str(flipped)!r}, '--out', {str(tmp_path / 'r')!r}, '--quiet'])", "sha256"),
        (f"eval_main(['--checkpoint', {str(evil)!r}, '--shards', {str(clean)!r}, '--quiet'])", "weights-only"),
    ):
        proc = subprocess.run(
            [sys.executable, "-c", f"import sys; from goalnet_model.cli import *; sys.exit({code})"],
            capture_output=True,
            text=True,
            cwd=ROOT,
            timeout=300,
        )
        assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
        lines = [line for line in proc.stderr.splitlines() if line.strip()]
        assert len(lines) == 1 and mentions in lines[0], proc.stderr
    assert not (tmp_path / "r").exists()
