"""goalnet_data.diagnostics: warnings with their cause, from hand-built rows (and map contexts)."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from hand_rows import make_context

from goalnet_data.diagnostics import DiagnosticCounts, Thresholds, diagnose_dataset, nearest_lane_m
from goalnet_data.scene.categories import AgentCategory

sys.path.insert(0, str(Path(__file__).parent / "sources" / "nuscenes"))
import itertools

from nuscenes_paths import REALDATA_MINI, has_realdata


def _table(speeds: list[float], goals: list[int], scenes: list[str] | None = None, parked: bool = False,
           category: AgentCategory = AgentCategory.CAR) -> pa.Table:
    n = len(speeds)
    return pa.table(
        {
            "scene_id": scenes or ["s0"] * n,
            "category": pa.array([category.value] * n, pa.int8()),
            "speed_mps": pa.array(speeds, pa.float32()),
            "num_goals": pa.array(goals, pa.int32()),
            "is_parked": [parked] * n,
        }
    )


def _codes(counts: DiagnosticCounts) -> set[str]:
    return {f.code for f in counts.findings()}


def test_clean_data_has_no_warnings() -> None:
    c = DiagnosticCounts()
    c.add(_table([8.0] * 50 + [0.0] * 10, [2] * 50 + [1] * 5 + [0] * 5))
    assert c.findings() == []


def test_moving_vehicles_without_goals_point_at_the_map() -> None:
    c = DiagnosticCounts()
    c.add(_table([8.0] * 20, [2] * 20, ["good"] * 20))
    c.add(_table([8.0] * 10, [0] * 9 + [1], ["offmap"] * 10))
    (f,) = [f for f in c.findings() if f.code == "zero_goals_moving"]
    assert f.count == 9 and f.share == pytest.approx(9 / 30, abs=1e-4)
    assert "lane map misses roads" in f.cause and f.scenes == ("offmap",)
    assert "map_not_covering" in _codes(c)  # no map context: the scene-level fallback names it too


def test_standing_vehicles_explain_a_high_zero_goal_share() -> None:
    c = DiagnosticCounts()
    c.add(_table([0.0] * 60 + [8.0] * 40, [0] * 55 + [1] * 5 + [2] * 40, ["lot"] * 60 + ["road"] * 40))
    (f,) = c.findings()
    assert f.code == "zero_goals_standing" and f.share == 0.55
    assert "no parked attribute" in f.cause and "lot" in f.scenes and "road" not in f.scenes
    flagged = DiagnosticCounts()
    flagged.add(_table([0.0] * 60 + [8.0] * 40, [0] * 55 + [1] * 5 + [2] * 40, parked=True))
    assert "does not mark parked" in flagged.findings()[0].cause
    summary = c.summary()
    assert summary["zero_goal_by_cause"]["standing vehicles (speed < 0.5 m/s)"] == 55


def test_non_vehicles_are_not_counted_as_vehicles() -> None:
    c = DiagnosticCounts()
    c.add(_table([8.0] * 10, [0] * 10, category=AgentCategory.PEDESTRIAN))
    c.add(_table([8.0] * 10, [2] * 10))
    assert "zero_goals_moving" not in _codes(c)


def test_far_from_lane_and_uncovered_map_with_map_context() -> None:
    near = make_context()
    far = dataclasses.replace(near, lane_xy=tuple(lane + np.float32(30.0) for lane in near.lane_xy))
    empty = dataclasses.replace(
        near,
        lane_xy=(),
        lane_ids=(),
        lane_type=np.zeros(0, np.int8),
        lane_is_intersection=np.zeros(0, bool),
        lane_light=np.zeros(0, np.int8),
    )
    c = DiagnosticCounts()
    table = _table([8.0] * 20, [2] * 20)
    c.add(table, [near] * 14 + [far] * 4 + [empty] * 2)
    found = {f.code: f for f in c.findings()}
    assert found["far_from_lane"].count == 6 and found["far_from_lane"].share == 0.3
    assert found["map_not_covering"].count == 2
    strict = c.findings(Thresholds(far_from_lane_share=0.5))
    assert "far_from_lane" not in {f.code for f in strict}


def test_nearest_lane_distance_matches_a_brute_force_oracle() -> None:
    rng = np.random.default_rng(3)
    lanes = [rng.normal(size=(int(rng.integers(2, 6)), 2)).astype(np.float32) * 10 for _ in range(5)]
    dense = np.vstack([np.linspace(a, b, 20001) for lane in lanes for a, b in itertools.pairwise(lane)])
    assert nearest_lane_m(lanes) == pytest.approx(np.hypot(dense[:, 0], dense[:, 1]).min(), abs=1e-3)
    assert nearest_lane_m([]) == float("inf")


@pytest.mark.realdata
@pytest.mark.skipif(not has_realdata(), reason=f"nuScenes-mini not found at {REALDATA_MINI}")
def test_real_nuscenes_mini_zero_goals_are_parked_cars(tmp_path: Path) -> None:
    from goalnet_data.pipeline.build import build_dataset
    from goalnet_data.pipeline.config import load_pipeline
    from goalnet_data.shards.dataset import open_dataset
    from goalnet_data.sources.nuscenes.build_source import NuScenesSource

    build_dataset(NuScenesSource(REALDATA_MINI, "v1.0-mini", "mini_val"), tmp_path / "ds", load_pipeline(None),
                  workers=1)
    counts = diagnose_dataset(open_dataset(str(tmp_path / "ds")))
    found = {f.code: f for f in counts.findings()}
    f = found["zero_goals_standing"]
    assert f.share > 0.8  # the 86 % for mini_val
    assert "no parked attribute" in f.cause
    s = counts.summary()
    assert s["parked_flagged_rows"] == 0
    assert s["zero_goal_by_cause"]["standing vehicles (speed < 0.5 m/s)"] > 0.9 * s["zero_goal_rows"]


def _context_table() -> pa.Table:
    """Real shard rows with map context (a toy scene through the build's scene_table)."""
    from goalnet_data.pipeline.build import scene_table
    from goalnet_data.pipeline.config import PipelineConfig
    from goalnet_data.pipeline.source import SourceScene, default_targets
    from goalnet_data.testing import toy_scene

    scene = toy_scene(num_agents=6, num_frames=20)
    ids = tuple(f"s@{t}" for t in scene.tracks.timestamps_us)
    table, _ = scene_table(SourceScene(scene, ids, default_targets(scene), "train"), PipelineConfig())
    return table


def test_vectorized_lane_distances_equal_nearest_lane_m_exactly() -> None:
    from goalnet_data.diagnostics import nearest_lane_distances
    from goalnet_data.map_context import map_context_batch, map_context_from_table

    table = _context_table()
    batch = map_context_batch(table)
    rows = np.arange(table.num_rows)
    fast = nearest_lane_distances(batch, rows)
    slow = [nearest_lane_m(map_context_from_table(table, int(i)).lane_xy) for i in rows]
    assert np.isfinite(fast).any() and fast.tolist() == slow
    picked = np.array([table.num_rows - 1, 0, 2])  # any subset, any order
    assert nearest_lane_distances(batch, picked).tolist() == [slow[i] for i in picked.tolist()]
    assert nearest_lane_distances(batch, np.zeros(0, np.int64)).shape == (0,)


def test_vectorized_lane_distances_on_one_point_empty_and_missing_lanes() -> None:
    from goalnet_data.diagnostics import nearest_lane_distances
    from goalnet_data.map_context import map_context_batch

    batch = map_context_batch(_context_table())
    lanes = [  # row 0: a one-point lane and a 2-segment lane; row 1: no lanes; row 2: an empty lane, a one-point one
        np.array([[3.0, 4.0]], np.float32),
        np.array([[-10.0, 1.0], [10.0, 1.0], [10.0, 9.0]], np.float32),
        np.zeros((0, 2), np.float32),
        np.array([[0.0, -7.0]], np.float32),
    ]
    hand = dataclasses.replace(
        batch,
        lane_points=np.vstack(lanes),
        lane_point_offsets=np.array([0, 1, 4, 4, 5], dtype=np.int64),
        lane_offsets=np.array([0, 2, 2, 4], dtype=np.int64),
    )
    got = nearest_lane_distances(hand, np.array([0, 1, 2])).tolist()
    assert got == [nearest_lane_m(lanes[:2]), float("inf"), nearest_lane_m(lanes[2:])]
    assert got[0] == 1.0 and got[2] == 7.0


def test_diagnose_tables_reads_the_map_context_of_every_moving_vehicle() -> None:
    from goalnet_data.diagnostics import diagnose_tables
    from goalnet_data.map_context import map_context_from_table

    table = _context_table()
    counts = diagnose_tables(table.to_batches(max_chunksize=7))
    speed = np.asarray(table.column("speed_mps").to_numpy())
    vehicle = np.isin(np.asarray(table.column("category").to_numpy()), [c.value for c in AgentCategory if c.is_vehicle])
    moving = np.flatnonzero(vehicle & (speed >= 1.0))
    assert len(moving) and counts.map_rows == table.num_rows
    expect = [nearest_lane_m(map_context_from_table(table, int(i)).lane_xy) for i in moving.tolist()]
    assert [d for ds in counts.lane_distance_m.values() for d in ds] == expect


# --- the fast paths against the slow references (tests/diagnostics_reference.py) ---------------------------------


def _random_rows(rng: np.random.Generator, n: int) -> pa.Table:
    """Rows with interleaved, unsorted and non-ASCII scene ids, every category, NaN speeds, nonzero offsets."""
    base = _context_table()
    picks = rng.integers(0, base.num_rows, n)
    table = base.take(pa.array(picks))
    names = ["z-scene", "a-scene", "ü-scène", "scene 10", "scene 9", ""]
    scenes = [names[k] for k in rng.integers(0, len(names), n)]
    speeds = rng.choice([0.0, 0.49, 0.5, 0.99, 1.0, 7.5, np.nan], n).astype(np.float32)
    cats = rng.choice([c.value for c in AgentCategory], n).astype(np.int8)
    goals = rng.choice([0, 0, 1, 3], n).astype(np.int32)
    parked = rng.random(n) < 0.2
    for name, values in (("scene_id", pa.array(scenes, pa.string())), ("speed_mps", pa.array(speeds)),
                         ("category", pa.array(cats)), ("num_goals", pa.array(goals)), ("is_parked", pa.array(parked))):
        table = table.set_column(table.column_names.index(name), name, values)
    return table


def _same_counts(a: DiagnosticCounts, b: DiagnosticCounts) -> None:
    assert (a.rows, a.parked_flagged, a.map_rows) == (b.rows, b.parked_flagged, b.map_rows)
    assert list(a.scenes) == list(b.scenes) and a.scenes == b.scenes  # insertion order too (ties in findings)
    assert list(a.lane_distance_m) == list(b.lane_distance_m) and a.lane_distance_m == b.lane_distance_m
    assert a.findings() == b.findings() and a.summary() == b.summary()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_counts_equal_the_per_scene_mask_reference(seed: int) -> None:
    from diagnostics_reference import add_reference

    from goalnet_data.diagnostics import lane_batch
    from goalnet_data.map_context import map_context_batch

    rng = np.random.default_rng(seed)
    fast, slow, lanes_only = DiagnosticCounts(), DiagnosticCounts(), DiagnosticCounts()
    for n in (0, 1, 37, 200):
        table = _random_rows(rng, n).slice(min(n, 3))  # a slice: offsets must be honoured
        fast.add(table, map_context_batch(table))
        lanes_only.add(table, lane_batch(table))
        add_reference(slow, table, True)
    assert slow.rows > 200 and slow.lane_distance_m
    _same_counts(fast, slow)
    _same_counts(lanes_only, slow)
    plain, plain_ref = DiagnosticCounts(), DiagnosticCounts()
    t = _random_rows(rng, 50)
    plain.add(t)
    add_reference(plain_ref, t, False)
    _same_counts(plain, plain_ref)


def test_diagnose_dataset_equals_the_batch_by_batch_reference(tmp_path: Path) -> None:
    from diagnostics_reference import diagnose_reference

    from goalnet_data.pipeline.build import build_dataset
    from goalnet_data.pipeline.config import PipelineConfig
    from goalnet_data.shards.dataset import open_dataset
    from goalnet_data.testing import ToySource

    cfg = PipelineConfig()
    cfg = dataclasses.replace(cfg, build=dataclasses.replace(cfg.build, record_batch_rows=7, shard_max_rows=40))
    build_dataset(ToySource(num_scenes=3, num_agents=6, num_frames=24), tmp_path / "ds", cfg, workers=1)
    ds = open_dataset(str(tmp_path / "ds"))
    assert len(ds.shards) >= 2
    fast, slow = diagnose_dataset(ds), diagnose_reference(ds)
    assert slow.map_rows == slow.rows > 0
    _same_counts(fast, slow)
