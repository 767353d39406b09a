"""goalnet-eval --export-mcap: the evaluated rows with their predicted modes and probabilities, as Foxglove MCAP."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hand_rows import read_back

from goalnet_data.export.mcap import TOPICS
from goalnet_model.cli import eval_main, train_main
from goalnet_model.loader import Selection, ShardStream


@pytest.mark.slow  # a full goalnet-eval pass over the toy dataset (its metrics dominate)
def test_eval_exports_predictions(toy_shards: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = tmp_path / "run"
    assert train_main(["--shards", str(toy_shards), "--out", str(run), "--max-steps", "2", "--hidden", "8",
                       "--quiet", "--device", "cpu"]) == 0  # fmt: skip
    bad = ["--checkpoint", str(run), "--shards", str(toy_shards), "--quiet", "--export-mcap", str(tmp_path / "x.txt")]
    assert eval_main(bad) == 1
    assert "unknown file type '.txt'" in capsys.readouterr().err
    out = tmp_path / "eval.mcap"
    args = ["--checkpoint", str(run), "--shards", str(toy_shards), "--quiet", "--device", "cpu"]
    assert eval_main([*args, "--export-mcap", str(out), "--export-modes", "3"]) == 0
    assert "Foxglove MCAP" in capsys.readouterr().out
    got = read_back(out)
    keys = {(s, a) for b in ShardStream(str(toy_shards), 256, Selection.EVAL) for s, a in zip(b.sample_id, b.actor_id,
                                                                                              strict=True)}  # fmt: skip
    objects = got[TOPICS["objects"]]
    assert {e.id for (_, _, m) in objects for e in m.entities} == {a for _, a in keys}
    preds = got[TOPICS["predictions"]]
    entities = [e for (_, _, m) in preds for e in m.entities]
    assert len(entities) == len(keys)  # one per evaluated row: only rows with a prediction are exported
    for e in entities[:50]:
        probs = [float(t.text.split(": ")[1]) for t in e.texts]
        assert 1 <= len(probs) <= 3 and probs == sorted(probs, reverse=True) and all(0 <= p <= 1 for p in probs)
        assert len(e.lines) == len(probs) and all(len(line.points) == 13 for line in e.lines)
    assert np.isfinite([p.x for e in entities for line in e.lines for p in line.points]).all()
