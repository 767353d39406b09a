"""Training and loading trust only verified data: tampering refused before a run folder exists, 0 training rows
refused, a NaN loss stops at its step, and the schedule sizes from the App. B.1 count."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import pyarrow.compute as pc
import pytest
import torch
from dataset_tamper import CASES, tampered_copy

from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import PipelineConfig
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.shards.selection import Selection, count_selected
from goalnet_data.shards.verify import DatasetIntegrityError
from goalnet_data.testing import ToySource
from goalnet_model import train as train_mod
from goalnet_model.config import ModelConfig, ModelKind, TrainConfig
from goalnet_model.loader import SceneFilter, ShardStream, count_rows, holdout_scenes
from goalnet_model.train import EmptyTrainingSetError, NonFiniteLossError, train


@pytest.mark.parametrize("name", ["bit-flip-middle", "wrong-shard-rows", "duplicate-entry", "one-record-batch"])
def test_tampered_data_is_refused_before_a_run_folder_exists(toy_shards: Path, tmp_path: Path, name: str) -> None:
    ds = tampered_copy(toy_shards, tmp_path / "ds", next(c for c in CASES if c.name == name))
    with pytest.raises(DatasetIntegrityError):
        ShardStream(str(ds), 32)
    with pytest.raises(DatasetIntegrityError):
        train(str(ds), tmp_path / "run", TrainConfig(model=ModelConfig(kind=ModelKind.CV)), "cpu", progress=False)
    assert not (tmp_path / "run").exists()


def test_no_verify_streams_without_checking(toy_shards: Path, tmp_path: Path) -> None:
    ds = tampered_copy(toy_shards, tmp_path / "ds", next(c for c in CASES if c.name == "wrong-total"))
    rows = sum(len(b) for b in ShardStream(str(ds), 64, Selection.ALL, verify=False))
    assert rows == open_dataset(str(toy_shards)).manifest.rows


def test_the_selection_is_one_definition(toy_shards: Path) -> None:
    ds = open_dataset(str(toy_shards))
    table = ds.read_all()
    for selection, count in (
        (Selection.TRAIN, ds.manifest.train_eligible_rows),
        (Selection.EVAL, ds.manifest.eval_eligible_rows),
    ):
        assert (
            count
            == count_selected(table, selection)
            == sum(len(b) for b in ShardStream(str(toy_shards), 97, selection))
        )
        kept = table.filter(pc.and_(table.column("has_full_future"), table.column("label_valid")))
        assert count <= kept.num_rows
    # parked and label_valid are part of the training selection, not only has_full_future
    parked_full = table.filter(pc.and_(table.column("has_full_future"), table.column("is_parked"))).num_rows
    assert ds.manifest.train_eligible_rows <= ds.manifest.counters["full_future_rows"] - parked_full
    held = holdout_scenes(ds, 0.34)
    f = SceneFilter(held, keep_listed=False)
    assert count_rows(ds, Selection.TRAIN, f) == sum(len(b) for b in ShardStream(str(toy_shards), 64, scene_filter=f))


def test_schedule_sizes_from_the_training_count(toy_shards: Path, tmp_path: Path) -> None:
    ds = open_dataset(str(toy_shards))
    cfg = TrainConfig(model=ModelConfig(hidden=8), epochs=1, batch_size=64, val_fraction=0.34)
    expected = count_rows(ds, Selection.TRAIN, SceneFilter(holdout_scenes(ds, 0.34), keep_listed=False))
    train(str(toy_shards), tmp_path / "run", cfg, "cpu", progress=False)
    steps = [line for line in (tmp_path / "run" / "log.jsonl").read_text().splitlines() if '"loss"' in line]
    assert steps
    from goalnet_model.checkpoint import read_meta

    assert read_meta(tmp_path / "run")[0].step == math.ceil(expected / 64)


def test_zero_training_rows_refused_before_anything_is_created(tmp_path: Path) -> None:
    short = tmp_path / "short"  # 12 frames: no actor has a full 6 s future
    result = build_dataset(ToySource(1, num_frames=12), short, PipelineConfig())
    assert result.rows > 0 and result.statistics["train_eligible_samples"] == 0
    with pytest.raises(EmptyTrainingSetError, match="no training rows"):
        train(str(short), tmp_path / "run", TrainConfig(model=ModelConfig(hidden=8)), "cpu", progress=False)
    assert not (tmp_path / "run").exists()


def test_nan_loss_stops_naming_the_step(toy_shards: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real = train_mod._LossStep.forward
    calls = {"n": 0}

    def forward(self: train_mod._LossStep, batch: object) -> torch.Tensor:
        calls["n"] += 1
        loss = real(self, batch)  # type: ignore[arg-type]
        return loss * float("nan") if calls["n"] == 3 else loss

    monkeypatch.setattr(train_mod._LossStep, "forward", forward)
    with pytest.raises(NonFiniteLossError, match=r"step 3 \(epoch 1\): the loss is not finite \(nan on rank 0\)"):
        train(
            str(toy_shards),
            tmp_path / "run",
            TrainConfig(model=ModelConfig(hidden=8), epochs=1, batch_size=16),
            "cpu",
            progress=False,
        )
    assert not (tmp_path / "run" / "checkpoint.pt").exists()
    shutil.rmtree(tmp_path / "run")
