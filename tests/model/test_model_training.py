"""Training end to end on toy shards: loss goes down, GoalNet beats constant velocity, resume, checkpoints, CLIs."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from goalnet_data.errors import SchemaVersionError
from goalnet_data.shards.schema import SCHEMA_VERSION
from goalnet_model.checkpoint import CheckpointError, load_checkpoint, read_meta
from goalnet_model.cli import eval_main, train_main
from goalnet_model.config import ModelConfig, ModelKind, TrainConfig
from goalnet_model.evaluate import evaluate
from goalnet_model.loader import Selection, ShardStream
from goalnet_model.models import build_model
from goalnet_model.train import RunExistsError, train
from goalnet_model.trajectory_sets import epsilon_cover, kmeans_anchors


def losses(run: Path) -> list[float]:
    return [r["loss"] for r in map(json.loads, (run / "log.jsonl").read_text().splitlines()) if "loss" in r]


@pytest.mark.slow
def test_goalnet_learns_and_beats_constant_velocity(toy_shards: Path, tmp_path: Path) -> None:
    cfg = TrainConfig(model=ModelConfig(hidden=32), epochs=8, batch_size=32, lr=3e-3, val_fraction=0.2)
    metrics = train(str(toy_shards), tmp_path / "goalnet", cfg, device_name="cpu", progress=False)
    curve = losses(tmp_path / "goalnet")
    lrs = [r["lr"] for r in map(json.loads, (tmp_path / "goalnet" / "log.jsonl").read_text().splitlines()) if "lr" in r]
    assert lrs[0] == pytest.approx(3e-3, rel=0.01) and lrs[-1] < 0.1 * lrs[0] and lrs == sorted(lrs, reverse=True)
    assert len(curve) >= 10 and np.mean(curve[-3:]) < 0.75 * curve[0]  # curve[0]: the first step
    cv = train(
        str(toy_shards),
        tmp_path / "cv",
        TrainConfig(model=ModelConfig(kind=ModelKind.CV), val_fraction=0.2),
        device_name="cpu",
        progress=False,
    )
    assert metrics["val"]["count"] == cv["val"]["count"] > 100
    assert metrics["val"]["min1_ade"] < 0.7 * cv["val"]["min1_ade"]
    assert metrics["val"]["min1_acte"] < cv["val"]["min1_acte"]


def test_resume_continues_and_refuses_to_clobber(toy_shards: Path, tmp_path: Path) -> None:
    run = tmp_path / "run"
    cfg = TrainConfig(model=ModelConfig(hidden=8), epochs=1, batch_size=64, max_steps=5)
    train(str(toy_shards), run, cfg, device_name="cpu", progress=False)
    meta, state = load_checkpoint(run)
    assert meta.step == 5 and meta.epoch == 0 and meta.schema_version.startswith("1.")
    assert meta.pipeline_hash.startswith("sha256:") and "val" in meta.metrics
    with pytest.raises(RunExistsError):
        train(str(toy_shards), run, cfg, device_name="cpu", progress=False)
    # resume: starts from the saved weights and step, runs to the new limit
    saved = {k: v.clone() for k, v in state["model"].items()}
    train(
        str(toy_shards),
        run,
        TrainConfig(model=ModelConfig(hidden=999), epochs=1, max_steps=9),
        device_name="cpu",
        resume=True,
        progress=False,
    )
    meta2, state2 = load_checkpoint(run)
    assert meta2.step == 9 and meta2.config.model.hidden == 8  # the run's own architecture
    assert any(not torch.equal(saved[k], state2["model"][k]) for k in saved)
    assert state2["optimizer"]["state"]  # optimizer state carried along
    model = build_model(meta2.config.model)
    model.load_state_dict(state2["model"])  # weights-only load round trips into a fresh model


def test_checkpoint_from_another_schema_major_is_refused(toy_shards: Path, tmp_path: Path) -> None:
    run = tmp_path / "cv"
    train(str(toy_shards), run, TrainConfig(model=ModelConfig(kind=ModelKind.CV)), device_name="cpu", progress=False)
    sidecar = json.loads((run / "checkpoint.json").read_text())
    sidecar["schema"]["version"] = "2.1.0"
    (run / "checkpoint.json").write_text(json.dumps(sidecar))
    with pytest.raises(SchemaVersionError, match=r"2\.1\.0.*" + re.escape(SCHEMA_VERSION)):
        read_meta(run)
    sidecar["schema"]["version"] = "1.0.0"
    sidecar["weights"]["sha256"] = "sha256:0"
    (run / "checkpoint.json").write_text(json.dumps(sidecar))
    with pytest.raises(CheckpointError, match="sha256"):
        load_checkpoint(run)


def test_trajectory_sets() -> None:
    rng = np.random.default_rng(0)
    t = np.arange(1, 13)[None, :, None] * 0.5
    speeds = rng.choice([2.0, 10.0], size=200)[:, None, None]
    futures = np.concatenate([speeds * t, np.zeros((200, 12, 1))], axis=-1) + rng.normal(0, 0.05, (200, 12, 2))
    anchors = kmeans_anchors(futures, 2)
    assert sorted(np.round(anchors[:, -1, 0]).tolist()) == [12.0, 60.0]
    cover = epsilon_cover(futures, 1.0)
    d = np.linalg.norm(futures[:, None] - cover[None], axis=-1).max(-1).min(-1)
    assert len(cover) <= 10 and (d <= 1.0).all()


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["mtp", "multipath", "covernet"])
def test_baselines_train_through_the_cli(toy_shards: Path, tmp_path: Path, kind: str) -> None:
    run = tmp_path / kind
    rc = train_main(
        [
            "--shards",
            str(toy_shards),
            "--out",
            str(run),
            "--model",
            kind,
            "--epochs",
            "1",
            "--hidden",
            "8",
            "--quiet",
            "--covernet-epsilon",
            "4",
        ]
    )
    assert rc == 0
    meta, state = load_checkpoint(run)
    assert meta.config.model.kind.value == kind
    model = build_model(meta.config.model)
    model.load_state_dict(state["model"])
    summary = evaluate(
        model, ShardStream(str(toy_shards), 128, Selection.EVAL, bev=meta.config.model.bev), torch.device("cpu")
    )
    assert summary["all"]["count"] > 0 and np.isfinite(summary["all"]["min1_ade"])


def test_cli_train_eval_submission_and_render(
    toy_shards: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert train_main([]) == 2  # usage error: --shards and --out are required
    run = tmp_path / "g2"
    rc = train_main(
        [
            "--shards",
            str(toy_shards),
            "--out",
            str(run),
            "--temporal-modes",
            "2",
            "--max-steps",
            "3",
            "--hidden",
            "8",
            "--quiet",
            "--device",
            "cpu",
        ]
    )
    assert rc == 0
    sub = tmp_path / "sub.json"
    out = tmp_path / "metrics.json"
    rc = eval_main(
        [
            "--checkpoint",
            str(run),
            "--shards",
            str(toy_shards),
            "--out",
            str(out),
            "--quiet",
            "--nuscenes-submission",
            str(sub),
            "--render",
            str(tmp_path / "png"),
            "--render-count",
            "2",
        ]
    )
    assert rc == 0
    printed = capsys.readouterr().out
    assert "| GoalNet-2T |" in printed and "min_1 ADE" in printed and "E[ADE]" in printed and "turning" in printed
    result = json.loads(out.read_text())
    assert result["model"] == "GoalNet-2T" and result["metrics"]["all"]["count"] > 0
    assert {"min1_ade", "min10_ade", "expected_ade", "minstar_acte", "mr5", "modes", "modes_std"} <= set(
        result["metrics"]["all"]
    )
    entries = json.loads(sub.read_text())
    manifest = json.loads((toy_shards / "manifest.json").read_text())
    assert len(entries) == manifest["rows"]  # every row of the split
    e = entries[0]
    assert set(e) == {"instance", "sample", "prediction", "probabilities"}
    pred = np.array(e["prediction"])
    assert (
        pred.ndim == 3 and pred.shape[1:] == (12, 2) and 1 <= len(pred) <= 25 and len(e["probabilities"]) == len(pred)
    )
    assert e["probabilities"] == sorted(e["probabilities"], reverse=True)
    assert len(list((tmp_path / "png").glob("*.png"))) == 2
    assert eval_main(["--checkpoint", str(tmp_path / "nope"), "--shards", str(toy_shards), "--quiet"]) == 1


def test_submission_is_in_the_global_frame_with_at_most_25_modes(toy_shards: Path, tmp_path: Path) -> None:
    from goalnet_data.shards.dataset import open_dataset
    from goalnet_model.batch import Batch
    from goalnet_model.evaluate import write_nuscenes_submission
    from goalnet_model.predictor import LossOutput, Prediction, Predictor

    class Oracle(Predictor):  # 30 modes: the truth (most probable) and 29 shifted copies
        def predict(self, batch: Batch) -> Prediction:
            shifts = torch.arange(30, dtype=torch.float32)[None, :, None, None]
            traj = batch.future_xy[:, None] + shifts
            probs = torch.softmax(-shifts[..., 0, 0].expand(len(batch), -1), -1)
            return Prediction(traj, probs, torch.ones_like(probs, dtype=torch.bool))

        def loss(self, batch: Batch) -> LossOutput:
            raise NotImplementedError

    path = tmp_path / "sub.json"
    n = write_nuscenes_submission(
        Oracle(), ShardStream(str(toy_shards), 64, Selection.TRAIN), torch.device("cpu"), path
    )
    entries = json.loads(path.read_text())
    assert n == len(entries) > 0
    table = open_dataset(str(toy_shards)).read_all().to_pylist()
    rows = {(r["actor_id"], r["sample_id"]): r for r in table}
    for e in entries[:50]:
        row = rows[(e["instance"], e["sample"])]
        x, y, yaw = row["world_from_actor"]
        fut = np.array(row["future_xy"])
        world = np.stack([x + np.cos(yaw) * fut[:, 0] - np.sin(yaw) * fut[:, 1],
                          y + np.sin(yaw) * fut[:, 0] + np.cos(yaw) * fut[:, 1]], -1)  # fmt: skip
        assert len(e["prediction"]) == 25
        np.testing.assert_allclose(np.array(e["prediction"][0]), world, atol=1e-3)
        assert e["probabilities"] == sorted(e["probabilities"], reverse=True)
