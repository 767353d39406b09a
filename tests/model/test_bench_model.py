"""benchmarks/bench_model.py: its device, worker and reference options work (CPU only; a GPU session runs it)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest
import torch

from goalnet_model.config import ModelConfig, ModelKind
from goalnet_model.loader import Selection, ShardStream

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def bench() -> ModuleType:
    spec = importlib.util.spec_from_file_location("bench_model", REPO / "benchmarks" / "bench_model.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_train_rate_and_latency_on_cpu_for_every_model(bench: ModuleType, toy_shards: Path) -> None:
    plain = list(ShardStream(str(toy_shards), 32, Selection.TRAIN))[:3]
    with_bev = list(ShardStream(str(toy_shards), 32, Selection.TRAIN, bev=ModelConfig().bev))[:3]
    assert {kind for _, kind, _ in bench.MODELS} == {k for k in ModelKind if k.trainable}
    for _, kind, modes in bench.MODELS:
        batches = with_bev if kind.uses_bev else plain
        assert bench.train_rate(batches, kind, modes, torch.device("cpu")) > 0
        assert bench.latency_ms(batches[0], kind, modes, torch.device("cpu"), repeats=1) > 0


def test_reference_raster_is_timed_in_the_same_process(bench: ModuleType, toy_shards: Path) -> None:
    reference = bench.load_reference_bev(REPO)  # this checkout as its own reference: same output
    tables = bench.record_batches(str(toy_shards), 32)[:2]
    cfg = ModelConfig().bev
    from goalnet_model.bev import map_bev_rasters

    assert (reference.map_bev_rasters(cfg, tables[0]) == map_bev_rasters(cfg, tables[0])).all()
    draws = {"ours": lambda t: map_bev_rasters(cfg, t), "reference": lambda t: reference.map_bev_rasters(cfg, t)}
    rates = bench.cpu_rates(tables, draws, repeats=3)
    assert set(rates) == {"ours", "reference"} and min(rates.values()) > 0


def test_cuda_without_a_gpu_is_a_one_line_error(bench: ModuleType, monkeypatch: pytest.MonkeyPatch) -> None:
    if torch.cuda.is_available():
        pytest.skip("a GPU is present")
    monkeypatch.setattr(sys, "argv", ["bench_model.py", "--device", "cuda"])
    with pytest.raises(SystemExit, match="cuda requested but"):
        bench.main()
    monkeypatch.setattr(sys, "argv", ["bench_model.py", "--workers", "-1"])
    with pytest.raises(SystemExit, match="--workers"):
        bench.main()


def test_reference_loader_is_another_checkouts_code_timed_alongside(bench: ModuleType, toy_shards: Path) -> None:
    """``load_reference`` wires the reference's bev -> batch -> loader together and leaves ours in place."""
    import goalnet_model.batch
    import goalnet_model.bev
    import goalnet_model.loader

    ref_bev, ref_batch, ref_loader = bench.load_reference(REPO)  # this checkout as its own reference
    assert sys.modules["goalnet_model.batch"] is goalnet_model.batch
    assert sys.modules["goalnet_model.bev"] is goalnet_model.bev
    assert ref_loader.batch_from_arrow is ref_batch.batch_from_arrow is not goalnet_model.batch.batch_from_arrow
    assert ref_batch.map_bev_rasters is ref_bev.map_bev_rasters is not goalnet_model.bev.map_bev_rasters
    ours = list(ShardStream(str(toy_shards), 64, Selection.TRAIN, shuffle=True, bev=ModelConfig().bev))
    theirs = list(ref_loader.ShardStream(str(toy_shards), 64, Selection.TRAIN, shuffle=True, bev=ModelConfig().bev))
    assert len(ours) == len(theirs) > 1
    for a, b in zip(ours, theirs, strict=True):
        assert a.actor_id == b.actor_id and torch.equal(a.bev, b.bev) and torch.equal(a.goal_rasters, b.goal_rasters)
    rates = bench.loader_rates(str(toy_shards), 64, True, 0, True, [goalnet_model.loader, ref_loader], epochs=1)
    assert len(rates) == 2 and min(rates) > 0
