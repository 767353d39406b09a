"""The dataset card: ``README.md`` in the dataset folder, as Hugging Face datasets have one.

It says what the dataset holds, how it was built, the schema version, its statistics and how to load it. It is
generated from the manifest (the manifest stays the source of truth; the card is for people).
"""

from __future__ import annotations

import json

from goalnet_data.shards import schema as S
from goalnet_data.shards.manifest import SHARD_DIR, Manifest

_STATS = (
    ("samples", "rows (one per sample and actor)"),
    ("train_eligible_samples", "rows the training selection keeps (App. B.1)"),
    ("eval_eligible_samples", "rows the evaluation selection keeps (App. B.1)"),
    ("goals_per_actor_mean", "goal paths per actor, mean"),
    ("goals_per_actor_std", "goal paths per actor, std"),
    ("zero_goal_share", "share of rows without a goal path"),
    ("followed_goal_share", "share of rows following a goal path"),
)


def dataset_card(m: Manifest) -> str:
    """The card's Markdown text."""
    source = json.dumps(dict(m.source), sort_keys=True)
    lines = [
        "---",
        f"dataset_id: {m.dataset_id}",
        f"schema: {m.schema.name} {m.schema.version}",
        "format: arrow",
        "configs:",
        "- config_name: default",
        f"  data_files: {SHARD_DIR}/*.arrow",
        "---",
        "",
        f"# goalnet dataset `{m.dataset_id}`",
        "",
        "Per-actor samples for map-adaptive goal-based trajectory prediction (GoalNet, CoRL 2020): history, "
        "kinematic state, neighbours, goal paths with their path rasters, rollouts, futures and auto-labels. "
        f"One row per (sample, actor): {m.rows} rows in {len(m.shards)} shard(s), {m.total_bytes / 1e6:.1f} MB, "
        f"{len(m.scene_ids)} scene(s).",
        "",
        "## How it was built",
        "",
        f"- tool: {m.created_by.get('tool', '')} (pyarrow {m.created_by.get('pyarrow', '')}), {m.created_at}",
        f"- source: `{source[:500]}`",
        f"- pipeline: `{m.pipeline.name}` {m.pipeline.hash}",
        f"- build fingerprint: {m.build_fingerprint}",
        f"- skipped inputs: {len(m.skipped)}" + (" (reasons in `manifest.json`)" if m.skipped else ""),
        "",
        "## Schema",
        "",
        f"`{m.schema.name}` version {m.schema.version}, fingerprint {m.schema.fingerprint}. Columns are described "
        "in each shard's Arrow field metadata and in `schemas/actor_sample.schema.json` of the goalnet repository.",
        "",
        "## Statistics",
        "",
        "| statistic | value |",
        "|---|---:|",
    ]
    lines += [f"| {label} | {m.statistics.get(key, '')} |" for key, label in _STATS]
    lines += [
        "",
        "## How to load it",
        "",
        "```python",
        "from goalnet_data.shards.dataset import open_dataset",
        "",
        "ds = open_dataset('.')  # verifies every shard against manifest.json",
        "table = ds.read_all()",
        "```",
        "",
        "`shards/` holds only Arrow IPC files, so other tools read it directly (without the verification):",
        "",
        "```python",
        "import pyarrow.dataset as pads",
        "",
        f"table = pads.dataset('{SHARD_DIR}', format='ipc').to_table()",
        "```",
        "",
        f"Check it with `goalnet-data validate . --expect-id {m.dataset_id}`. Tensor shapes: history "
        f"({S.HISTORY_POINTS}, 2), future ({S.FUTURE_STEPS}, 2), goal paths (N, {S.GOAL_POINTS}, 2), rasters "
        f"(N, {', '.join(str(n) for n in S.RASTER_SHAPE)}).",
        "",
    ]
    return "\n".join(lines)
