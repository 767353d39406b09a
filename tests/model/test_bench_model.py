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
