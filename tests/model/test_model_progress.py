"""Training / evaluation progress: the step bar and the row-counting stream."""

from __future__ import annotations

import io
import json
import time
from pathlib import Path

import pytest

from goalnet_data.pipeline import progress as P
from goalnet_data.shards.dataset import open_dataset
from goalnet_model.loader import Selection, ShardStream
from goalnet_model.progress import ProgressBar, ProgressStream


@pytest.fixture
def fast(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(P, "LOG_INTERVAL_S", 0.01)


def test_step_bar_shows_loss_rate_and_eta(fast: None) -> None:
    out = io.StringIO()
    bar = ProgressBar(4, label="epoch 1/2 ", stream=out)
    for i in range(4):
        time.sleep(0.02)
        bar.update(32, f"loss {1.0 / (i + 1):.3f}")
    bar.close()
    last = out.getvalue().splitlines()[-1]
    assert "\r" not in out.getvalue()
    assert last.startswith("epoch 1/2: 4/4 steps (100%)") and "ETA" in last and "loss 0.250" in last
    assert "samples/s" in last and bar.samples == 128 and bar.samples_per_s > 0


def test_progress_stream_counts_rows_against_the_manifest(
    toy_shards: Path, fast: None, capsys: pytest.CaptureFixture[str]
) -> None:
    stats = json.loads((toy_shards / "manifest.json").read_text())["statistics"]
    stream = ProgressStream(str(toy_shards), 50, Selection.EVAL)
    assert stream.expected_rows() == stats["eval_eligible_samples"]
    rows = sum(len(b) for b in stream)
    assert rows == sum(len(b) for b in ShardStream(str(toy_shards), 50, Selection.EVAL))
    err = capsys.readouterr().err
    assert err.splitlines()[-1].startswith(f"eval: {rows}/{rows} rows (100%)")
    quiet = ProgressStream(str(toy_shards), 50, Selection.ALL, progress=False)
    assert quiet.expected_rows() == open_dataset(str(toy_shards)).manifest.rows
    sum(len(b) for b in quiet)
    assert capsys.readouterr().err == ""


def test_an_estimate_that_was_too_low_grows(fast: None) -> None:
    out = io.StringIO()
    bar = ProgressBar(2, label="epoch 1/1 ", stream=out)
    for _ in range(5):
        time.sleep(0.02)
        bar.update(1)
    bar.close()
    last = out.getvalue().splitlines()[-1]
    assert last.startswith("epoch 1/1: 5/5 steps (100%)"), last
