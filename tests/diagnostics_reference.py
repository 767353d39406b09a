"""Slow references for goalnet_data.diagnostics' fast paths (test oracles only).

``add_reference`` is ``DiagnosticCounts.add`` as it was before the per-scene counts became one ``bincount``:
one boolean mask per scene and one dict look-up per moving row. ``diagnose_reference`` is ``diagnose_dataset``
as it was: every record batch counted alone, all ``map_*`` columns read and turned into a full MapContextBatch.
"""

from __future__ import annotations

import numpy as np
import pyarrow as pa

from goalnet_data.diagnostics import (
    _COLUMNS,
    _VEHICLE_VALUES,
    MOVING_MPS,
    STANDING_MPS,
    DiagnosticCounts,
    _SceneCounts,
    nearest_lane_distances,
)
from goalnet_data.map_context import map_context_batch
from goalnet_data.render import has_map_context
from goalnet_data.shards.dataset import ShardDataset


def add_reference(counts: DiagnosticCounts, table: pa.Table, with_map: bool) -> None:
    """The old ``DiagnosticCounts.add(table, map_context_batch(table) if with_map else None)``."""
    if table.num_rows == 0:
        return
    col = {c: np.asarray(table.column(c).to_numpy(zero_copy_only=False)) for c in _COLUMNS}
    speed = np.nan_to_num(col["speed_mps"].astype(np.float64))
    vehicle = np.isin(col["category"].astype(np.int64), _VEHICLE_VALUES)
    zero = col["num_goals"].astype(np.int64) == 0
    moving = vehicle & (speed >= MOVING_MPS)
    standing = vehicle & (speed < STANDING_MPS)
    counts.rows += table.num_rows
    counts.parked_flagged += int(col["is_parked"].astype(bool).sum())
    scene_ids = col["scene_id"].astype(str)
    for scene in np.unique(scene_ids):
        m = scene_ids == scene
        c = counts.scenes.setdefault(str(scene), _SceneCounts())
        c.vehicles += int((m & vehicle).sum())
        c.moving += int((m & moving).sum())
        c.moving_zero += int((m & moving & zero).sum())
        c.standing += int((m & standing).sum())
        c.standing_zero += int((m & standing & zero).sum())
        c.zero += int((m & zero).sum())
    if not with_map:
        return
    counts.map_rows += table.num_rows
    rows = np.flatnonzero(moving)
    distances = nearest_lane_distances(map_context_batch(table), rows).tolist()
    for i, d in zip(rows.tolist(), distances, strict=True):
        counts.lane_distance_m.setdefault(str(scene_ids[i]), []).append(d)


def diagnose_reference(dataset: ShardDataset) -> DiagnosticCounts:
    """The old ``diagnose_dataset``: batch by batch, every map context column."""
    counts = DiagnosticCounts()
    for index, info in enumerate(dataset.shards):
        names = dataset.open_shard(index).schema.names
        wanted = [n for n in names if n in _COLUMNS or n.startswith("map_")]
        options = pa.ipc.IpcReadOptions(included_fields=[names.index(n) for n in wanted])
        with dataset.location.filesystem.open_input_file(dataset.shard_path(info)) as fh:
            reader = pa.ipc.open_file(fh, options=options)
            for b in range(reader.num_record_batches):
                table = pa.Table.from_batches([reader.get_batch(b)])
                add_reference(counts, table, has_map_context(table.column_names))
    return counts
