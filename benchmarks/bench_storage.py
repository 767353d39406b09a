"""Local disk vs an S3-compatible server (moto, 127.0.0.1): upload, verify, and loader samples/s, same run.

    python benchmarks/bench_storage.py [--scenes 6] [--repeats 3]

Builds one dataset locally (the reference), publishes it to a moto S3 server started on a free port, then
times, ``--repeats`` times each, medians printed: verifying every shard (hash + read-back checks) and one
training-selection epoch through :class:`goalnet_model.loader.ShardStream`, from the local folder and from the
bucket. moto is an in-process Python server, so the S3 figures bound the overhead of the pyarrow S3 path and an
HTTP round trip per request, not a real object store's throughput. Needs ``moto[server]>=5.2.2``.
"""

from __future__ import annotations

import argparse
import logging
import os
import socket
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import pyarrow.fs as pafs  # noqa: E402
import torch  # noqa: E402

from goalnet_data.pipeline.build import build_dataset  # noqa: E402
from goalnet_data.pipeline.config import BuildOptions, PipelineConfig  # noqa: E402
from goalnet_data.shards import verify as V  # noqa: E402
from goalnet_data.shards.dataset import open_dataset  # noqa: E402
from goalnet_data.shards.publish import publish  # noqa: E402
from goalnet_data.shards.storage import DatasetLocation  # noqa: E402
from goalnet_data.testing import ToySource  # noqa: E402
from goalnet_model.loader import Selection, ShardStream  # noqa: E402


def _median(fn: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        V._VERIFIED.clear()  # measure the real work, not the per-process cache
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> int:
    """Run the comparison and print a Markdown table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", type=int, default=6)
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    from moto.server import ThreadedMotoServer

    torch.set_num_threads(1)
    logging.getLogger("werkzeug").setLevel(logging.ERROR)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    for k, v in (("AWS_ACCESS_KEY_ID", "x"), ("AWS_SECRET_ACCESS_KEY", "x"), ("AWS_DEFAULT_REGION", "us-east-1")):
        os.environ[k] = v
    server = ThreadedMotoServer(ip_address="127.0.0.1", port=port, verbose=False)
    server.start()
    try:
        pafs.S3FileSystem(endpoint_override=f"127.0.0.1:{port}", scheme="http", allow_bucket_creation=True).create_dir(
            "bench"
        )
        with tempfile.TemporaryDirectory() as tmp:
            local = Path(tmp) / "ds"
            build_dataset(ToySource(args.scenes), local, PipelineConfig(build=BuildOptions(shard_max_rows=500)))
            m = open_dataset(str(local)).manifest
            uri = f"s3://bench/ds?endpoint_override=127.0.0.1:{port}&scheme=http&region=us-east-1"
            location = DatasetLocation.from_uri(uri)
            upload = _median(lambda: publish(local, location, overwrite=True), args.repeats)
            rows: list[tuple[str, float, float]] = []
            for name, where in (("local", str(local)), ("s3 (moto)", uri)):
                verify = _median(lambda w=where: open_dataset(w).verify_all(), args.repeats)
                epoch = _median(
                    lambda w=where: sum(len(b) for b in ShardStream(w, 64, Selection.TRAIN, verify=False)),
                    args.repeats,
                )
                rows.append((name, verify, epoch))
        mb = m.total_bytes / 1e6
        print(f"dataset: {m.rows} rows, {len(m.shards)} shards, {mb:.1f} MB; medians of {args.repeats}")
        print(f"upload to s3 (moto): {upload:.2f} s ({mb / upload:.1f} MB/s)")
        print("| where | verify_all s | MB/s | one TRAIN epoch s | samples/s | epoch vs local |")
        print("|---|---:|---:|---:|---:|---:|")
        for name, verify, epoch in rows:
            print(
                f"| {name} | {verify:.2f} | {mb / verify:.1f} | {epoch:.2f} | {m.train_eligible_rows / epoch:,.0f} | "
                f"{epoch / rows[0][2]:.2f}x |"
            )
    finally:
        server.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
