"""Model performance: loader samples/s vs training samples/s, and inference latency per batch.

Usage::

    python benchmarks/bench_model.py [--shards DIR] [--device cpu|cuda|auto] [--threads N] [--workers 0,2]
        [--reference-repo /path/to/main]

Without ``--shards`` it builds toy shards (goalnet_data.testing.ToySource) in a temporary directory. The
requirement checked: data loading is at least 10x the training step throughput (``loader / train``), per model
(GoalNet-1T/2T read path rasters; MTP, MultiPath and CoverNet also rasterize the BEV image in the loader; the
``_cached`` loader keeps decoded rows and, for the BEV models, the rendered rasters across epochs
(``ShardStream(cache_bytes=..., bev_cache_bytes=...)``, goalnet-train's defaults), so
``<model>_loader_cached_over_train`` is the ratio training sees from its second epoch on). It
also times the map BEV rasterization alone (``bev_map_raster_only_samples_per_s_cpu``, process CPU time on one
thread, median of 7 passes, target >= 10k per core) and batch assembly without BEV, with the map BEV and with
the older goal-path-only BEV, in the same run (the goal-path raster's own rate is derived from the last two).

``--workers`` takes a comma-separated list: the loader is timed with each number of DataLoader worker processes
(``loader_samples_per_s*_w<N>``), and ``<model>_best_loader_over_train`` is the best of them over the training
rate (with the worker count that gave it). ``--device cuda`` (or ``auto``) trains on the GPU, named in
``device_name``; the loader always runs on the CPU, so the ratios say whether N workers keep that GPU fed.
``--reference-repo`` loads another checkout's ``goalnet_model/bev.py``, ``batch.py`` and ``loader.py`` (e.g.
main's) into this process: its map raster and batch assembly are timed interleaved with this one's on the same
batches (``*_reference_samples_per_s_cpu``, ratios ``*_over_reference``), and its loader's epochs interleaved with
this one's for each setting (best of 3 epochs each, wall clock: ``loader_samples_per_s*_reference``,
``loader*_over_reference``): on a shared machine only a same-run ratio means anything. The ``loader / train``
ratios compare rates measured minutes apart, so machine load changes them more than the ``_over_reference`` ones.
"""

from __future__ import annotations

import argparse
import importlib.util
import inspect
import json
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

import pyarrow as pa
import torch

import goalnet_model.loader as loader_module
from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import BuildOptions, PipelineConfig
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.testing import ToySource
from goalnet_model.batch import Batch, batch_from_arrow
from goalnet_model.bev import map_bev_rasters
from goalnet_model.config import BevConfig, ModelConfig, ModelKind, TrainConfig
from goalnet_model.loader import Selection, ShardStream, resolve_device
from goalnet_model.models import build_model


def loader_rates(
    uri: str, batch_size: int, bev: bool, workers: int, cached: bool, modules: list[Any], epochs: int = 3
) -> list[float]:
    """Rows/s of each loader module's stream (``goalnet_model.loader`` or :func:`load_reference`'s).

    After a first epoch (which fills the caches when ``cached``: decoded rows kept in memory and, with ``bev``, the
    rendered BEV rasters where the module's stream has ``bev_cache_bytes``, at goalnet-train's default budget:
    what training does by default), ``epochs`` more are
    timed (wall clock: workers are other processes), the modules' epochs interleaved so that all see the same
    machine load; each module's best epoch counts (a shared machine only ever slows an epoch down).
    """
    cfg = ModelConfig().bev if bev else None
    cache = (1 << 31) if cached else 0
    streams = []
    for m in modules:
        extra = {}
        if cached and bev and "bev_cache_bytes" in inspect.signature(m.ShardStream).parameters:
            extra["bev_cache_bytes"] = TrainConfig().bev_cache_mb << 20  # goalnet-train's default
        streams.append(
            m.ShardStream(uri, batch_size, Selection.TRAIN, shuffle=True, bev=cfg, cache_bytes=cache, **extra)
        )
    loaders = [m.make_loader(s, workers) for m, s in zip(modules, streams, strict=True)]
    for loader in loaders:
        for _ in loader:
            pass
    best = [0.0] * len(modules)
    for epoch in range(1, epochs + 1):
        for i, (stream, loader) in enumerate(zip(streams, loaders, strict=True)):
            stream.set_epoch(epoch)
            rows = 0
            t0 = time.perf_counter()
            for b in loader:
                rows += len(b)
            best[i] = max(best[i], rows / (time.perf_counter() - t0))
    return best


def record_batches(uri: str, batch_size: int) -> list[pa.RecordBatch]:
    """Up to 16 full record batches of ``batch_size`` rows of the dataset."""
    return [t for t in open_dataset(uri).read_all().to_batches(batch_size) if t.num_rows == batch_size][:16]


def cpu_rates(
    tables: list[pa.RecordBatch], draws: dict[str, Callable[[pa.RecordBatch], object]], repeats: int = 7
) -> dict[str, float]:
    """Rows/s of each ``draw`` over the tables (process CPU time, median over ``repeats`` interleaved passes)."""
    times: dict[str, list[float]] = {name: [] for name in draws}
    for draw in draws.values():
        draw(tables[0])
    for _ in range(repeats):
        for name, draw in draws.items():
            t0 = time.process_time()
            for t in tables:
                draw(t)
            times[name].append(time.process_time() - t0)
    rows = sum(t.num_rows for t in tables)
    return {name: rows / sorted(v)[len(v) // 2] for name, v in times.items()}


def _load_module(repo: Path, name: str) -> ModuleType:
    path = repo / "goalnet_model" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"reference_goalnet_{name}", path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"bench_model: cannot load {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def load_reference_bev(repo: Path) -> ModuleType:
    """``repo/goalnet_model/bev.py`` as a separate module (its imports resolve to this checkout's packages)."""
    return _load_module(repo, "bev")


def load_reference(repo: Path) -> tuple[ModuleType, ModuleType, ModuleType]:
    """``repo``'s ``bev``, ``batch`` and ``loader`` modules, each importing the others of ``repo`` (everything
    else, goalnet_data and the config included, resolves to this checkout's packages)."""
    names = ("goalnet_model.bev", "goalnet_model.batch")
    saved = {n: sys.modules[n] for n in names}
    try:
        bev = _load_module(repo, "bev")
        sys.modules["goalnet_model.bev"] = bev
        batch = _load_module(repo, "batch")
        sys.modules["goalnet_model.batch"] = batch
        loader = _load_module(repo, "loader")
    finally:
        sys.modules.update(saved)
    return bev, batch, loader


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


MODELS = (
    ("goalnet-1t", ModelKind.GOALNET, 1),
    ("goalnet-2t", ModelKind.GOALNET, 2),
    ("mtp", ModelKind.MTP, 1),
    ("multipath", ModelKind.MULTIPATH, 1),
    ("covernet", ModelKind.COVERNET, 1),
)


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--shards", default=None)
    p.add_argument("--device", default="cpu", help="cpu, cuda, cuda:N or auto (the training step's device)")
    p.add_argument("--threads", type=int, default=0)
    p.add_argument("--workers", default="0", help="comma-separated DataLoader worker counts to time the loader with")
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--reference-repo", type=Path, default=None, help="also time this checkout's bev.py (e.g. main)")
    args = p.parse_args()
    workers = [int(w) for w in str(args.workers).split(",") if w.strip()]
    if not workers or min(workers) < 0:
        raise SystemExit("bench_model: --workers must list worker counts >= 0, e.g. 0,2")
    if args.threads:
        torch.set_num_threads(args.threads)
    try:
        device = resolve_device(args.device)
    except ValueError as e:
        raise SystemExit(f"bench_model: {e}") from None
    reference = load_reference(args.reference_repo) if args.reference_repo is not None else None
    with tempfile.TemporaryDirectory() as tmp:
        uri = args.shards
        if uri is None:
            uri = str(Path(tmp) / "toy")
            build_dataset(
                ToySource(num_scenes=12), uri, PipelineConfig(build=BuildOptions(shard_max_rows=800)), workers=1
            )
        results: dict[str, object] = {
            "device": str(device),
            "device_name": torch.cuda.get_device_name(device) if device.type == "cuda" else "cpu",
            "threads": torch.get_num_threads(),
            "workers": workers,
        }
        cached_rate: dict[tuple[bool, int], float] = {}
        for w in workers:
            for bev in (False, True):
                for cached in (False, True):
                    key = f"loader_samples_per_s{'_bev' if bev else ''}{'_cached' if cached else ''}"
                    modules = [loader_module] if reference is None else [loader_module, reference[2]]
                    rates = [round(r, 1) for r in loader_rates(uri, args.batch_size, bev, w, cached, modules)]
                    rate = rates[0]
                    results[f"{key}_w{w}"] = rate
                    if cached:
                        cached_rate[(bev, w)] = rate
                    if w == workers[0]:
                        results[key] = rate
                    if reference is not None:
                        results[f"{key}_reference_w{w}"] = rates[1]
                        results[f"{key.replace('_samples_per_s', '')}_over_reference_w{w}"] = round(rate / rates[1], 2)
        bev_cfg, legacy = ModelConfig().bev, BevConfig(map_context=False)
        tables = record_batches(uri, args.batch_size)
        draws: dict[str, Callable[[pa.RecordBatch], object]] = {
            "bev_map_raster_only": lambda t: map_bev_rasters(bev_cfg, t),
            "batch_no_bev": batch_from_arrow,
            "batch_map_bev": lambda t: batch_from_arrow(t, bev_cfg),
            "batch_goal_path_bev": lambda t: batch_from_arrow(t, legacy),
        }
        if reference is not None:
            ref_bev, ref_batch = reference[0], reference[1]
            draws["bev_map_raster_reference"] = lambda t: ref_bev.map_bev_rasters(bev_cfg, t)
            draws["batch_no_bev_reference"] = ref_batch.batch_from_arrow
            draws["batch_map_bev_reference"] = lambda t: ref_batch.batch_from_arrow(t, bev_cfg)
        rates = cpu_rates(tables, draws)
        for key, value in rates.items():
            results[f"{key}_samples_per_s_cpu"] = round(value, 1)
        results["bev_goal_path_raster_only_samples_per_s_cpu"] = round(
            1 / (1 / rates["batch_goal_path_bev"] - 1 / rates["batch_no_bev"]), 1
        )
        if reference is not None:
            for ours, ref in (
                ("bev_map_raster", "bev_map_raster_only"),
                ("batch_no_bev", "batch_no_bev"),
                ("batch_map_bev", "batch_map_bev"),
            ):
                results[f"{ours}_over_reference"] = round(rates[ref] / rates[f"{ours}_reference"], 2)
        plain = list(ShardStream(uri, args.batch_size, Selection.TRAIN, shuffle=True))
        with_bev = list(ShardStream(uri, args.batch_size, Selection.TRAIN, shuffle=True, bev=ModelConfig().bev))
        for name, kind, modes in MODELS:
            batches = with_bev if kind.uses_bev else plain
            rate = train_rate(batches, kind, modes, device)
            results[f"{name}_train_samples_per_s"] = round(rate, 1)
            bev_key = "_bev" if kind.uses_bev else ""
            for suffix in ("", "_cached"):
                loader = results[f"loader_samples_per_s{bev_key}{suffix}"]
                assert isinstance(loader, float)
                results[f"{name}_loader{suffix}_over_train"] = round(loader / rate, 1)
            best = max(workers, key=lambda w: cached_rate[(kind.uses_bev, w)])
            ratio = round(cached_rate[(kind.uses_bev, best)] / rate, 1)
            results[f"{name}_best_loader_over_train"] = {"workers": best, "ratio": ratio}
            results[f"{name}_latency_ms_per_batch_{args.batch_size}"] = round(
                latency_ms(batches[0], kind, modes, device), 2
            )
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
