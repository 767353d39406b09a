"""Map-style GoalNetDataset: milliseconds per random row, against the streaming loader's ms per row.

Usage::

    python benchmarks/bench_dataset.py [--shards DIR] [--rows N] [--repeats R]

Without ``--shards`` it builds toy shards (goalnet_data.testing.ToySource) in a temporary directory. Figures
are medians over ``--repeats`` runs in this one process; on a shared machine only the ratios are stable.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import BuildOptions, PipelineConfig
from goalnet_data.testing import ToySource
from goalnet_model import GoalNetDataset, collate
from goalnet_model.loader import Selection, ShardStream


def random_rows_ms(ds: GoalNetDataset, rows: int, seed: int) -> float:
    idx = np.random.default_rng(seed).integers(0, len(ds), size=rows)
    t0 = time.perf_counter()
    for i in idx:
        ds[int(i)]
    return 1e3 * (time.perf_counter() - t0) / rows


def sequential_rows_ms(ds: GoalNetDataset, rows: int) -> float:
    t0 = time.perf_counter()
    for i in range(min(rows, len(ds))):
        ds[i]
    return 1e3 * (time.perf_counter() - t0) / min(rows, len(ds))


def stream_ms(uri: str) -> float:
    t0 = time.perf_counter()
    n = sum(len(b) for b in ShardStream(uri, 64, Selection.ALL))
    return 1e3 * (time.perf_counter() - t0) / n


def collate_ms(ds: GoalNetDataset, batch: int) -> float:
    items = [ds[i] for i in range(batch)]
    t0 = time.perf_counter()
    collate(items)
    return 1e3 * (time.perf_counter() - t0) / batch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, allow_abbrev=False)
    parser.add_argument("--shards", default=None)
    parser.add_argument("--rows", type=int, default=300)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        uri = args.shards
        if uri is None:
            uri = str(Path(tmp) / "toy")
            build_dataset(ToySource(num_scenes=8), uri, PipelineConfig(build=BuildOptions()), workers=1)
        t0 = time.perf_counter()
        ds = GoalNetDataset(uri, selection=Selection.ALL)
        index_s = time.perf_counter() - t0
        cold = GoalNetDataset(uri, selection=Selection.ALL, cache_batches=0)
        res = {
            "random row, 4 decoded batches cached": [random_rows_ms(ds, args.rows, r) for r in range(args.repeats)],
            "random row, no cache": [random_rows_ms(cold, args.rows, r) for r in range(args.repeats)],
            "sequential row, cached": [sequential_rows_ms(ds, args.rows) for _ in range(args.repeats)],
            "collate per row (B=64)": [collate_ms(ds, min(64, len(ds))) for _ in range(args.repeats)],
            "ShardStream per row (reference)": [stream_ms(uri) for _ in range(args.repeats)],
        }
        ref = statistics.median(res["ShardStream per row (reference)"])
        print(f"dataset {uri}: {len(ds)} rows, index built in {index_s * 1e3:.0f} ms")
        for name, values in res.items():
            med = statistics.median(values)
            print(f"  {name:38s} {med:7.3f} ms/row  ({med / ref:5.1f}x the streaming loader)")


if __name__ == "__main__":
    main()
