"""The shard row check refuses non-physical values and passes clean rows untouched."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pytest

from goalnet_data.errors import PhysicalValueError
from goalnet_data.pipeline.build import scene_table
from goalnet_data.pipeline.config import PipelineConfig
from goalnet_data.pipeline.physical import check_rows
from goalnet_data.pipeline.source import SourceScene, default_targets
from goalnet_data.testing import toy_scene


@pytest.fixture(scope="module")
def table() -> pa.Table:
    scene = toy_scene(num_agents=6, num_frames=20)
    ids = tuple(f"s@{t}" for t in scene.tracks.timestamps_us)
    t, _ = scene_table(SourceScene(scene, ids, default_targets(scene), "train"), PipelineConfig())
    assert t.num_rows > 10
    return t


def _with(table: pa.Table, name: str, row: int, value: float) -> pa.Table:
    col = table.column(name).combine_chunks()
    if pa.types.is_fixed_size_list(col.type):
        shape = []
        t = col.type
        while pa.types.is_fixed_size_list(t):
            shape.append(t.list_size)
            t = t.value_type
        flat = col
        for _ in shape:
            flat = flat.flatten()
        v = np.asarray(flat.to_numpy()).reshape(len(col), -1).copy()
        v[row, 0] = value
        out: pa.Array = pa.array(v.reshape(-1), type=t)
        for n in reversed(shape):
            out = pa.FixedSizeListArray.from_arrays(out, n)
    else:
        v = np.asarray(col.to_numpy()).copy()
        v[row] = value
        out = pa.array(v, type=col.type)
    return table.set_column(table.schema.get_field_index(name), table.schema.field(name), out)


def test_clean_rows_pass(table: pa.Table) -> None:
    check_rows(table)


@pytest.mark.parametrize(
    ("name", "value", "match"),
    [
        ("length_m", np.inf, "not a finite number"),
        ("length_m", 1e30, r"outside \(0, 30\]"),
        ("width_m", 0.0, r"outside \(0, 30\]"),
        ("length_m", -4.0, r"outside \(0, 30\]"),
        ("length_m", 31.0, r"outside \(0, 30\]"),
        ("speed_mps", 2e15, r"outside \[0, 100\]"),
        ("speed_mps", np.nan, "not a finite number"),
        ("world_from_actor", np.nan, "not a finite number"),
        ("history_xy", -np.inf, "not a finite number"),
    ],
)
def test_non_physical_values_are_refused_naming_the_row(table: pa.Table, name: str, value: float, match: str) -> None:
    bad = _with(table, name, 3, value)
    with pytest.raises(PhysicalValueError, match=match) as info:
        check_rows(bad)
    msg = str(info.value)
    assert f"field {name}" in msg and str(table.column("actor_id")[3].as_py()) in msg


def test_inf_is_allowed_only_where_the_schema_says(table: pa.Table) -> None:
    col = table.column("goal_max_cross_track_m").combine_chunks()
    values = np.asarray(col.values.to_numpy()).copy()
    assert len(values)
    values[0] = np.inf
    ok = table.set_column(
        table.schema.get_field_index("goal_max_cross_track_m"),
        table.schema.field("goal_max_cross_track_m"),
        pa.ListArray.from_arrays(col.offsets, pa.array(values, type=pa.float32())),
    )
    check_rows(ok)
    values[0] = np.nan
    bad = ok.set_column(
        ok.schema.get_field_index("goal_max_cross_track_m"),
        ok.schema.field("goal_max_cross_track_m"),
        pa.ListArray.from_arrays(col.offsets, pa.array(values, type=pa.float32())),
    )
    with pytest.raises(PhysicalValueError, match="goal_max_cross_track_m"):
        check_rows(bad)


def test_neighbour_sizes_are_checked_only_in_valid_slots(table: pa.Table) -> None:
    valid = np.asarray(table.column("neighbors_valid").combine_chunks().flatten().to_numpy(zero_copy_only=False))
    valid = valid.reshape(table.num_rows, -1)
    row = int(np.argmax(valid[:, 0]))
    assert valid[row, 0]
    with pytest.raises(PhysicalValueError, match="neighbors_size"):
        check_rows(_with(table, "neighbors_size", row, 1e6))
    empty = int(np.argmin(valid[:, 0])) if not valid[:, 0].all() else None
    if empty is not None:  # an empty slot holds 0 by convention: not a size
        check_rows(_with(table, "neighbors_size", empty, 0.0))


@pytest.mark.parametrize("name", ["goal_paths_xy", "goal_rasters", "neighbors_past_xy", "future_xy"])
def test_the_failing_row_is_named_in_any_chunk_of_a_ragged_or_nested_column(table: pa.Table, name: str) -> None:
    """Several record batches (a scene's rows come in chunks), a NaN in one row of a later chunk: that row is named."""
    goals = np.asarray(table.column("num_goals").to_numpy())
    with_goals = np.flatnonzero(goals > 0) if name.startswith("goal_") else np.arange(table.num_rows)
    row = int(with_goals[len(with_goals) // 2 + 1])
    split = row - 1  # the row lands in the second of three chunks
    col = table.column(name).combine_chunks()
    leaves = col
    while pa.types.is_list(leaves.type) or pa.types.is_fixed_size_list(leaves.type):
        leaves = leaves.flatten()
    before = col.slice(0, row)
    while pa.types.is_list(before.type) or pa.types.is_fixed_size_list(before.type):
        before = before.flatten()
    values = np.asarray(leaves.to_numpy()).copy()
    values[len(before)] = np.nan  # the first leaf of `row`
    bad_leaves = pa.array(values, type=leaves.type)
    rebuilt = _rebuild(col, bad_leaves)
    bad = table.set_column(table.schema.get_field_index(name), table.schema.field(name), rebuilt)
    chunked = pa.Table.from_batches(
        [b for part in (bad.slice(0, split), bad.slice(split, 3), bad.slice(split + 3)) for b in part.to_batches()]
    )
    assert chunked.column(name).num_chunks >= 3
    with pytest.raises(PhysicalValueError, match=f"field {name}") as info:
        check_rows(chunked)
    msg = str(info.value)
    assert f"sample {table.column('sample_id')[row].as_py()}:" in msg
    assert f"actor {table.column('actor_id')[row].as_py()}:" in msg


def _rebuild(col: pa.Array, leaves: pa.Array) -> pa.Array:
    """``col``'s nesting (offsets, list sizes) around new leaf values (col unsliced, no nulls)."""
    if pa.types.is_fixed_size_list(col.type):
        return pa.FixedSizeListArray.from_arrays(_rebuild(col.values, leaves), col.type.list_size)
    if pa.types.is_list(col.type):
        return pa.ListArray.from_arrays(col.offsets, _rebuild(col.values, leaves))
    return leaves


def _all_finite_oracle(v: np.ndarray, inf_allowed: bool) -> bool:
    """The elementwise check the two-reduction fast path replaces."""
    ok = np.isfinite(v)
    if inf_allowed:
        ok |= v == np.inf
    return bool(ok.all())


@pytest.mark.parametrize("dtype", [np.float16, np.float32, np.float64])
def test_the_all_finite_fast_path_equals_the_elementwise_check(dtype: type) -> None:
    from goalnet_data.pipeline.physical import _all_finite

    rng = np.random.default_rng(3)
    specials = [np.nan, -np.nan, np.inf, -np.inf, -0.0, 0.0, np.finfo(dtype).max, -np.finfo(dtype).max]
    for n in (0, 1, 2, 15, 16, 17, 64, 1000):
        base = (rng.normal(size=n) * 10).astype(dtype)
        cases = [base]
        for special in specials:
            for at in {0, n // 2, n - 1} if n else set():
                v = base.copy()
                v[at] = special
                cases.append(v)
        if n >= 2:
            both = base.copy()
            both[0], both[-1] = np.inf, np.nan  # +inf allowed, but a NaN after it is not
            cases.append(both)
            all_inf = np.full(n, np.inf, dtype=dtype)
            cases.append(all_inf)
        for v in cases:
            for inf_allowed in (False, True):
                assert _all_finite(v, inf_allowed) == _all_finite_oracle(v, inf_allowed), (v, inf_allowed)
