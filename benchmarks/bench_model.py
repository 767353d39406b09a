"""Model performance: loader samples/s vs training samples/s, and inference latency per batch.

Usage::

    python benchmarks/bench_model.py [--shards DIR] [--device cpu|cuda] [--threads N] [--workers N]

Without ``--shards`` it builds toy shards (goalnet_data.testing.ToySource) in a temporary directory. The
requirement checked: data loading is at least 10x the training step throughput (``loader / train``), per model
family (GoalNet reads path rasters; the baselines also rasterize the BEV image in the loader). It also times the
map BEV rasterization alone (``bev_map_raster_only_samples_per_s_cpu``, process CPU time on one thread, target
>= 10k per core) and batch assembly without BEV, with the map BEV and with the older goal-path-only BEV, in the
same run (the goal-path raster's own rate is derived from the last two).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import pyarrow as pa
import torch

from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import BuildOptions, PipelineConfig
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.testing import ToySource
from goalnet_model.batch import Batch, batch_from_arrow
from goalnet_model.bev import map_bev_rasters
from goalnet_model.config import BevConfig, ModelConfig, ModelKind
from goalnet_model.loader import Selection, ShardStream, make_loader
from goalnet_model.models import build_model


def loader_rate(uri: str, batch_size: int, bev: bool, workers: int, cached: bool) -> float:
    """Rows/s of the second epoch (``cached``: decoded rows kept in memory from the first)."""
    cfg = ModelConfig().bev if bev else None
    stream = ShardStream(
        uri, batch_size, Selection.TRAIN, shuffle=True, bev=cfg, cache_bytes=(1 << 31) if cached else 0
    )
    loader = make_loader(stream, workers)
    for _ in loader:  # first epoch: fills the cache
        pass
    stream.set_epoch(1)
    rows = 0
    t0 = time.perf_counter()
    for b in loader:
        rows += len(b)
    return rows / (time.perf_counter() - t0)


def cpu_rate(uri: str, batch_size: int, draw: Callable[[pa.RecordBatch], object], repeats: int = 5) -> float:
    """Rows/s of ``draw`` over 16 record batches (process CPU time, median over ``repeats`` passes)."""
    tables = [t for t in open_dataset(uri).read_all().to_batches(batch_size) if t.num_rows == batch_size][:16]
    draw(tables[0])
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        for t in tables:
            draw(t)
        times.append(time.process_time() - t0)
    return len(tables) * batch_size / sorted(times)[len(times) // 2]


def train_rate(batches: list[Batch], kind: ModelKind, modes: int, device: torch.device) -> float:
    cfg = ModelConfig(kind=kind, temporal_modes=modes)
    model = build_model(cfg, torch.randn(cfg.num_anchors, 12, 2) * 10).to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    on_device = [b.to(device) for b in batches]
    for b in on_device[:2]:  # warm-up
        model.loss(b).loss.backward()
    rows = 0
    if device.type == "cuda":
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    for b in on_device:
        loss = model.loss(b).loss
        opt.zero_grad()
        loss.backward()
        opt.step()
        rows += len(b)
    if device.type == "cuda":
        torch.cuda.synchronize()
    return rows / (time.perf_counter() - t0)


@torch.no_grad()
def latency_ms(batch: Batch, kind: ModelKind, modes: int, device: torch.device, repeats: int = 10) -> float:
    cfg = ModelConfig(kind=kind, temporal_modes=modes)
    model = build_model(cfg, torch.randn(cfg.num_anchors, 12, 2) * 10).to(device).eval()
    b = batch.to(device)
    model.predict(b)
    if device.type == "cuda":
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    for _ in range(repeats):
        model.predict(b)
    if device.type == "cuda":
        torch.cuda.synchronize()
    return (time.perf_counter() - t0) / repeats * 1000


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--shards", default=None)
    p.add_argument("--device", default="cpu")
    p.add_argument("--threads", type=int, default=0)
    p.add_argument("--workers", type=int, default=0)
    p.add_argument("--batch-size", type=int, default=64)
    args = p.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    device = torch.device(args.device)
    with tempfile.TemporaryDirectory() as tmp:
        uri = args.shards
        if uri is None:
            uri = str(Path(tmp) / "toy")
            build_dataset(
                ToySource(num_scenes=12), uri, PipelineConfig(build=BuildOptions(shard_max_rows=800)), workers=1
            )
        results: dict[str, object] = {
            "device": str(device),
            "threads": torch.get_num_threads(),
            "workers": args.workers,
        }
        for bev in (False, True):
            for cached in (False, True):
                key = f"loader_samples_per_s{'_bev' if bev else ''}{'_cached' if cached else ''}"
                results[key] = round(loader_rate(uri, args.batch_size, bev, args.workers, cached), 1)
        bev_cfg, legacy = ModelConfig().bev, BevConfig(map_context=False)
        rates = {
            "bev_map_raster_only": cpu_rate(uri, args.batch_size, lambda t: map_bev_rasters(bev_cfg, t)),
            "batch_no_bev": cpu_rate(uri, args.batch_size, batch_from_arrow),
            "batch_map_bev": cpu_rate(uri, args.batch_size, lambda t: batch_from_arrow(t, bev_cfg)),
            "batch_goal_path_bev": cpu_rate(uri, args.batch_size, lambda t: batch_from_arrow(t, legacy)),
        }
        for key, value in rates.items():
            results[f"{key}_samples_per_s_cpu"] = round(value, 1)
        results["bev_goal_path_raster_only_samples_per_s_cpu"] = round(
            1 / (1 / rates["batch_goal_path_bev"] - 1 / rates["batch_no_bev"]), 1
        )
        plain = list(ShardStream(uri, args.batch_size, Selection.TRAIN, shuffle=True))
        with_bev = list(ShardStream(uri, args.batch_size, Selection.TRAIN, shuffle=True, bev=ModelConfig().bev))
        for name, kind, modes in (
            ("goalnet-1t", ModelKind.GOALNET, 1),
            ("goalnet-2t", ModelKind.GOALNET, 2),
            ("mtp", ModelKind.MTP, 1),
            ("multipath", ModelKind.MULTIPATH, 1),
        ):
            batches = with_bev if kind.uses_bev else plain
            rate = train_rate(batches, kind, modes, device)
            results[f"{name}_train_samples_per_s"] = round(rate, 1)
            for suffix in ("", "_cached"):
                loader = results[f"loader_samples_per_s{'_bev' if kind.uses_bev else ''}{suffix}"]
                assert isinstance(loader, float)
                results[f"{name}_loader{suffix}_over_train"] = round(loader / rate, 1)
            results[f"{name}_latency_ms_per_batch_{args.batch_size}"] = round(
                latency_ms(batches[0], kind, modes, device), 2
            )
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
