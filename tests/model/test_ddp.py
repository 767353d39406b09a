"""Training under torchrun: 2 real gloo ranks on CPU.

Checks that the ranks read disjoint rows that together cover the selection, that only rank 0 prints, logs and
writes checkpoints, that the parameters are identical across ranks, that uneven shards do not hang a rank, and
that one step with global batch B on 2 ranks equals one step on 1 process with the same rows.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import torch

from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import BuildOptions, PipelineConfig
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.testing import ToySource
from goalnet_model.checkpoint import load_checkpoint
from goalnet_model.config import ModelConfig, ModelKind, TrainConfig
from goalnet_model.distributed import DEBUG_DIR_ENV, RankContext, parameter_hash
from goalnet_model.loader import SceneFilter, Selection, ShardStream, holdout_scenes
from goalnet_model.models import build_model
from goalnet_model.train import train

ROOT = Path(__file__).resolve().parents[2]
TRAIN_FLAGS = ["--model", "goalnet", "--hidden", "16", "--constant-lr", "--threads", "1", "--device", "cpu"]


def torchrun(tmp: Path, name: str, args: list[str]) -> tuple[Path, dict[int, dict[str, Any]], dict[int, str]]:
    """Run 2 ranks of ``python -m goalnet_model.cli``; returns (run dir, debug dump per rank, output per rank)."""
    run, debug, logs = tmp / name, tmp / f"{name}-debug", tmp / f"{name}-logs"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2"]
    cmd += ["--log-dir", str(logs), "--redirects", "3", "-m", "goalnet_model.cli", "--out", str(run), *args]
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1", **{DEBUG_DIR_ENV: str(debug)})
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300, check=False)
    output: dict[int, str] = {}
    for log in logs.rglob("std*.log"):
        rank = int(log.parent.name)
        output[rank] = output.get(rank, "") + log.read_text()
    assert proc.returncode == 0, f"torchrun failed:\n{proc.stderr[-3000:]}\n{output}"
    dumps = {r: json.loads((debug / f"rank-{r}.json").read_text()) for r in (0, 1)}
    return run, dumps, output


@pytest.fixture(scope="module")
def uneven(tmp_path_factory: pytest.TempPathFactory) -> Path:
    # 3 shards for 2 ranks: rank 0 reads 2, rank 1 reads 1, so rank 1 runs out of rows half-way through the epoch
    out = tmp_path_factory.mktemp("ddp") / "toy"
    build_dataset(ToySource(num_scenes=6), out, PipelineConfig(build=BuildOptions(shard_max_rows=500)))
    assert len(open_dataset(str(out)).shards) == 3
    return out


def selected_rows(uri: Path, held: frozenset[str]) -> list[tuple[str, str]]:
    stream = ShardStream(str(uri), 4096, Selection.TRAIN, scene_filter=SceneFilter(held, keep_listed=False))
    out: list[tuple[str, str]] = []
    for t in stream.iter_tables():
        out.extend(zip(t["sample_id"].to_pylist(), t["actor_id"].to_pylist(), strict=True))
    return out


@pytest.mark.slow
def test_two_ranks_cover_the_selection_once_with_rank0_output_and_equal_parameters(
    uneven: Path, tmp_path: Path
) -> None:
    # 2 DataLoader workers a rank: 4 readers for 3 shards, so the split is by record batch
    args = ["--shards", str(uneven), "--epochs", "1", "--batch-size", "64", "--workers", "2", *TRAIN_FLAGS]
    run, dumps, output = torchrun(tmp_path, "uneven", args)
    # disjoint rows that together cover the training selection (hold-out scenes excluded)
    held = holdout_scenes(open_dataset(str(uneven)), TrainConfig().val_fraction)
    assert held  # the hold-out is in play
    rows0 = [tuple(r) for r in dumps[0]["rows"]]
    rows1 = [tuple(r) for r in dumps[1]["rows"]]
    assert len(set(rows0)) == len(rows0) and len(set(rows1)) == len(rows1)
    assert not set(rows0) & set(rows1)
    expected = selected_rows(uneven, held)
    assert sorted(rows0 + rows1) == sorted(expected)
    # the same number of steps on both ranks: as many as the rank with more batches (32 rows a rank) needs
    batches = [dumps[r]["batches"] for r in (0, 1)]
    for r, rows in enumerate((rows0, rows1)):
        assert -(-len(rows) // 32) <= batches[r] <= len(rows) // 32 + 2  # at most a short batch per worker
    assert batches[0] != batches[1]  # the split really was uneven (2 shards vs 1)
    assert dumps[0]["steps"] == dumps[1]["steps"] == max(batches)
    assert dumps[0]["params_sha256"] == dumps[1]["params_sha256"]
    meta, state = load_checkpoint(run)
    model = build_model(meta.config.model)
    model.load_state_dict(state["model"])
    assert parameter_hash(model) == dumps[0]["params_sha256"]
    assert meta.step == dumps[0]["steps"] and meta.config.batch_size == 64
    # only rank 0 prints and logs; one log line per logged step
    assert output[1].strip() == "", output[1]
    assert "GoalNet" in output[0] and "final loss" in output[0]
    logged = [json.loads(line).get("step") for line in (run / "log.jsonl").read_text().splitlines()]
    assert len(logged) == len(set(logged)) and 1 in logged


@pytest.fixture(scope="module")
def two_scenes(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ddp") / "two"
    src = ToySource(num_scenes=3, num_agents=6, num_frames=24)  # 144 rows a scene
    build_dataset(src, out, PipelineConfig(build=BuildOptions(shard_max_rows=200)))  # shards of 2 scenes and 1
    assert [s.rows for s in open_dataset(str(out)).shards] == [288, 144]  # unequal: a plain mean of the ranks'
    return out  # gradients would differ from the global batch's


@pytest.mark.slow
def test_one_step_on_two_ranks_equals_one_step_on_one_process(two_scenes: Path, tmp_path: Path) -> None:
    rows = len(selected_rows(two_scenes, frozenset()))
    batch = 2 * rows  # per rank: `rows` >= its shard's rows, so each rank trains on all of its shard at once
    common = ["--shards", str(two_scenes), "--max-steps", "1", "--batch-size", str(batch), "--val-fraction", "0"]
    run2, dumps, _ = torchrun(tmp_path, "two", [*common, *TRAIN_FLAGS])
    assert sorted(len(dumps[r]["rows"]) for r in (0, 1)) == [rows // 3, 2 * rows // 3]

    torch.set_num_threads(1)
    model_cfg = ModelConfig(kind=ModelKind.GOALNET, hidden=16)
    cfg = TrainConfig(model=model_cfg, batch_size=batch, max_steps=1, cosine_decay=False, val_fraction=0.0)
    run1 = tmp_path / "one"
    train(str(two_scenes), run1, cfg, device_name="cpu", progress=False)

    torch.manual_seed(cfg.seed)
    start = build_model(model_cfg).state_dict()
    (_, s1), (_, s2) = load_checkpoint(run1), load_checkpoint(run2)
    lr = cfg.lr
    loss1, loss2 = (json.loads((r / "log.jsonl").read_text().splitlines()[0])["loss"] for r in (run1, run2))
    assert loss2 == pytest.approx(loss1, rel=1e-5)  # the global batch's mean loss, not a mean of the ranks'
    moved = 0
    for name, p0 in start.items():
        d1, d2 = s1["model"][name] - p0, s2["model"][name] - p0
        torch.testing.assert_close(d2, d1, rtol=1e-3, atol=1e-3 * lr, msg=name)  # float sums in another order
        moved += int((d1.abs() > 0.1 * lr).sum())
    assert moved > 100  # the step really changed the parameters (so the comparison could fail)


def test_local_batch_is_the_global_batch_split_over_the_ranks() -> None:
    assert RankContext().local_batch(64) == 64
    ctx = RankContext(rank=1, world=4)
    assert ctx.local_batch(64) == 16 and not ctx.is_main and ctx.distributed
    with pytest.raises(ValueError, match="multiple of the 4 ranks"):
        ctx.local_batch(30)
