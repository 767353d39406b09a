"""Tamper x command matrix: ``python scripts/tamper_matrix.py`` prints a Markdown table.

Each row is a tampering of a small built dataset (``tests/dataset_tamper.py``), each column a command run
in-process; a cell is the exit status and the field the one-line error names (``ok`` for exit 0).
"""

from __future__ import annotations

import contextlib
import io
import re
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

from dataset_tamper import CASES, tampered_copy  # noqa: E402

from goalnet_data.cli import main as data_main  # noqa: E402
from goalnet_data.pipeline.build import build_dataset  # noqa: E402
from goalnet_data.pipeline.config import BuildOptions, PipelineConfig  # noqa: E402
from goalnet_data.testing import ToySource  # noqa: E402
from goalnet_model.cli import eval_main, train_main  # noqa: E402

FIELD = re.compile(r"field (\S+?):|(not valid JSON|not allowed|absolute|outside the dataset root|missing|duplicate)")


def _cell(fn: Callable[[list[str]], int], argv: list[str]) -> str:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = fn(argv)
        except BaseException as exc:  # a traceback would be a bug: show it in the table
            return f"TRACEBACK {type(exc).__name__}"
    if rc == 0:
        return "ok"
    text = err.getvalue() + out.getvalue()
    m = FIELD.search(text)
    return f"{rc}: {(m.group(1) or m.group(2)) if m else text.strip()[:40]}"


def main() -> int:
    """Build, train a constant-velocity run, then print the matrix."""
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        clean = t / "clean"
        build_dataset(ToySource(3), clean, PipelineConfig(build=BuildOptions(shard_max_rows=150, record_batch_rows=32)))
        run = t / "run"
        assert _cell(train_main, ["--shards", str(clean), "--out", str(run), "--model", "cv", "--quiet"]) == "ok"
        cols = ["inspect", "validate", "render", "train", "eval"]
        print("| tampering | " + " | ".join(cols) + " |")
        print("|---|" + "---|" * len(cols))
        for i, case in enumerate([c for c in CASES if c.name != "fifo-outside"]):
            ds = str(tampered_copy(clean, t / f"ds{i}", case))
            cells = [
                _cell(data_main, ["inspect", ds]),
                _cell(data_main, ["validate", ds]),
                _cell(data_main, ["render", ds, "--sample", "toy-0-s8", "--out", str(t / f"r{i}.png")]),
                _cell(train_main, ["--shards", ds, "--out", str(t / f"run{i}"), "--model", "cv", "--quiet"]),
                _cell(eval_main, ["--checkpoint", str(run), "--shards", ds, "--quiet"]),
            ]
            print(f"| {case.name} | " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
