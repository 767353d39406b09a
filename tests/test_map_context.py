"""Per-row map context (goalnet_data.map_context): clipping, lights, controls, polygons, shard round trip."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pyarrow as pa
import pytest

from goalnet_data.config import MapContextConfig
from goalnet_data.features import compute_features
from goalnet_data.map import LaneGraph, LaneSpec, LightState, StopLine, StopLineType, TrafficLight
from goalnet_data.map.builders import straight
from goalnet_data.map_context import (
    ControlKind,
    MapContextBuilder,
    PolygonKind,
    empty_map_context,
    map_context_batch,
    map_context_from_table,
)
from goalnet_data.pipeline.rows import feature_rows
from goalnet_data.scene.scene import Scene
from goalnet_data.shards import schema as S
from goalnet_data.testing import lane_following_tracks, toy_scene

CFG = MapContextConfig(ahead_m=40.0, behind_m=16.0, half_width_m=28.0, lane_spacing_m=2.0)


def scene_of(specs: list[LaneSpec], **kw: object) -> Scene:
    graph = LaneGraph.from_specs(specs)
    tracks = lane_following_tracks(graph, 1, 4, seed=0)
    return Scene("hand", "hand", tracks, graph, **kw)  # type: ignore[arg-type]


def table_of(builder: MapContextBuilder, poses: np.ndarray, ts: list[int]) -> pa.Table:
    cols = builder.columns(poses, ts)
    fields = [c.field() for c in S.COLUMNS if c.name in cols]
    return pa.Table.from_arrays([cols[f.name] for f in fields], schema=pa.schema(fields))


def inside(xy: np.ndarray, cfg: MapContextConfig = CFG) -> bool:
    eps = 1e-4
    return bool(
        (xy[:, 0] >= -cfg.behind_m - eps).all()
        and (xy[:, 0] <= cfg.ahead_m + eps).all()
        and (np.abs(xy[:, 1]) <= cfg.half_width_m + eps).all()
    )


def test_straight_lane_is_clipped_exactly_at_the_window() -> None:
    scene = scene_of([LaneSpec("a", straight([-100.0, 3.0], [100.0, 3.0]))])
    ctx = map_context_from_table(table_of(MapContextBuilder(scene, CFG), np.array([[0.5, 0.0, 0.0]]), [0]), 0)
    assert ctx.lane_ids == ("a",)
    xy = ctx.lane_xy[0]
    assert xy.dtype == np.float32 and inside(xy)
    assert xy[0, 0] == pytest.approx(-16.0, abs=1e-4) and xy[-1, 0] == pytest.approx(40.0, abs=1e-4)
    np.testing.assert_allclose(xy[:, 1], 3.0, atol=1e-5)
    assert len(xy) == 2  # a straight lane simplifies to its two clipped end points
    assert (np.diff(xy[:, 0]) > 0).all()  # the direction of travel is kept


def test_curved_lane_keeps_points_within_the_tolerance() -> None:
    theta = np.linspace(0.0, math.pi / 6, 200)
    arc_line = np.stack([60.0 * np.sin(theta), 60.0 - 60.0 * np.cos(theta)], axis=-1)  # left curve, radius 60 m
    scene = scene_of([LaneSpec("arc", arc_line)])
    dense = MapContextBuilder(scene, dataclasses.replace(CFG, lane_tolerance_m=0.0, quantum_m=0.0))
    ctx = map_context_from_table(table_of(MapContextBuilder(scene, CFG), np.array([[0.0, 0.0, 0.0]]), [0]), 0)
    xy = ctx.lane_xy[0].astype(np.float64)
    assert 4 <= len(xy) < len(dense.points)
    # every densely resampled point lies within tolerance + quantum of the stored polyline
    seg_a, seg_b = xy[:-1], xy[1:]
    d = seg_b - seg_a
    rel = dense.points[:, None, :] - seg_a[None]
    t = np.clip((rel * d[None]).sum(-1) / (d * d).sum(-1)[None], 0.0, 1.0)
    dist = np.linalg.norm(rel - t[..., None] * d[None], axis=-1).min(axis=1)
    assert dist.max() <= CFG.lane_tolerance_m + CFG.quantum_m
    assert np.linalg.norm(dense.points[:-1] - dense.points[1:], axis=1).max() <= 2.0 + 1e-9  # 2 m resampling


def test_rotated_actor_frame_and_lane_behind_is_absent() -> None:
    # actor at (10, 10) heading north (+y): world point (10, 30) is 20 m ahead, (0, 10) is 10 m to its left
    scene = scene_of(
        [
            LaneSpec("north", straight([10.0, 0.0], [10.0, 100.0])),
            LaneSpec("west", straight([10.0, 10.0], [-60.0, 10.0])),
            LaneSpec("far", straight([200.0, 0.0], [300.0, 0.0])),
        ]
    )
    table = table_of(MapContextBuilder(scene, CFG), np.array([[10.0, 10.0, math.pi / 2]]), [0])
    ctx = map_context_from_table(table, 0)
    by_id = dict(zip(ctx.lane_ids, ctx.lane_xy, strict=True))
    assert set(by_id) == {"north", "west"}
    np.testing.assert_allclose(by_id["north"][:, 1], 0.0, atol=1e-4)
    assert by_id["north"][0, 0] == pytest.approx(-10.0, abs=1e-4)  # the lane starts 10 m behind
    assert by_id["north"][-1, 0] == pytest.approx(40.0, abs=1e-4)
    np.testing.assert_allclose(by_id["west"][:, 0], 0.0, atol=1e-4)
    assert by_id["west"][-1, 1] == pytest.approx(28.0, abs=1e-4)  # runs to the left edge


def test_lane_leaving_and_reentering_gives_two_pieces() -> None:
    u_turn = np.array([[0.0, 0.0], [60.0, 0.0], [60.0, 10.0], [0.0, 10.0]])
    scene = scene_of([LaneSpec("u", u_turn)])
    ctx = map_context_from_table(table_of(MapContextBuilder(scene, CFG), np.array([[0.0, 0.0, 0.0]]), [0]), 0)
    assert ctx.lane_ids == ("u", "u")
    first, second = ctx.lane_xy
    assert first[-1, 0] == pytest.approx(40.0, abs=1e-4) and first[-1, 1] == pytest.approx(0.0, abs=1e-4)
    assert second[0, 0] == pytest.approx(40.0, abs=1e-4) and second[0, 1] == pytest.approx(10.0, abs=1e-4)
    assert second[-1, 0] == pytest.approx(0.0, abs=1e-4)


def _reference_pieces(line: np.ndarray, box: tuple[float, float, float, float]) -> list[np.ndarray]:
    """Slow oracle: densely sample the polyline, keep the inside runs."""
    pieces, cur = [], []
    for a, b in itertools.pairwise(line):
        for t in np.linspace(0.0, 1.0, 401)[:-1]:
            p = a + t * (b - a)
            ok = box[0] <= p[0] <= box[1] and box[2] <= p[1] <= box[3]
            if ok:
                cur.append(p)
            elif cur:
                pieces.append(np.array(cur))
                cur = []
    p = line[-1]
    if box[0] <= p[0] <= box[1] and box[2] <= p[1] <= box[3]:
        cur.append(p)
    if cur:
        pieces.append(np.array(cur))
    return [q for q in pieces if len(q) >= 2]


@pytest.mark.parametrize("seed", range(6))
def test_random_polylines_match_a_dense_sampling_oracle(seed: int) -> None:
    rng = np.random.default_rng(seed)
    line = np.cumsum(rng.normal(0.0, 15.0, (12, 2)), axis=0)
    pose = np.array([line[:, 0].mean(), line[:, 1].mean(), rng.uniform(-math.pi, math.pi)])
    scene = scene_of([LaneSpec("r", line)])
    builder = MapContextBuilder(scene, CFG)
    ctx = map_context_from_table(table_of(builder, pose[None], [0]), 0)
    # oracle on the resampled centerline in the actor frame
    pts = builder.points
    c, s = math.cos(pose[2]), math.sin(pose[2])
    d = pts - pose[:2]
    local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], axis=-1)
    ref = _reference_pieces(local, builder.box)
    assert len(ctx.lane_xy) == len(ref)
    for got, want in zip(ctx.lane_xy, ref, strict=True):
        assert inside(got)
        np.testing.assert_allclose(got[0], want[0], atol=0.1)
        np.testing.assert_allclose(got[-1], want[-1], atol=0.1)
        # every stored point lies on the oracle piece
        dist = np.linalg.norm(got[:, None] - want[None], axis=-1).min(axis=1)
        assert dist.max() < 0.1


def test_lane_light_state_at_the_sample_time_most_restrictive_wins() -> None:
    specs = [
        LaneSpec("in", straight([-50.0, 0.0], [0.0, 0.0]), successors=("cross",)),
        LaneSpec("cross", straight([0.0, 0.0], [30.0, 0.0])),
        LaneSpec("other", straight([0.0, 5.0], [30.0, 5.0])),
    ]
    green = TrafficLight("g", [0.0, 1.0], ("cross",), np.array([100, 200]), np.array([3, 1], np.int8))
    red = TrafficLight("r", [0.0, 2.0], ("cross",), np.array([100]), np.array([1], np.int8))
    only_green = TrafficLight("g2", [0.0, 6.0], ("other",), np.array([100]), np.array([3], np.int8))
    scene = scene_of(specs, traffic_lights=(green, red, only_green))
    b = MapContextBuilder(scene, CFG)
    table = table_of(b, np.array([[-5.0, 0.0, 0.0]] * 2), [50, 150])
    before, during = map_context_from_table(table, 0), map_context_from_table(table, 1)
    assert dict(zip(before.lane_ids, before.lane_light.tolist(), strict=True)) == {
        "in": LightState.UNKNOWN.value,
        "cross": LightState.UNKNOWN.value,  # before the first report
        "other": LightState.UNKNOWN.value,
    }
    assert dict(zip(during.lane_ids, during.lane_light.tolist(), strict=True)) == {
        "in": LightState.UNKNOWN.value,
        "cross": LightState.RED.value,  # green and red: red wins
        "other": LightState.GREEN.value,
    }
    kinds = during.control_kind.tolist()
    assert kinds == [ControlKind.TRAFFIC_LIGHT.value] * 3
    np.testing.assert_allclose(during.control_xy[0], [[5.0, 1.0], [5.0, 1.0]], atol=1e-5)  # degenerate


def test_stop_lines_become_clipped_segments_with_their_kind() -> None:
    specs = [LaneSpec("a", straight([-50.0, 0.0], [50.0, 0.0]))]
    box = np.array([[10.0, -3.0], [10.5, -3.0], [10.5, 3.0], [10.0, 3.0]])  # a 6 m line across the road
    long_line = np.array([[20.0, -50.0], [20.5, -50.0], [20.5, 50.0], [20.0, 50.0]])  # crosses the side edges
    stops = (
        StopLine("s", box, StopLineType.STOP_SIGN),
        StopLine("y", box + [5.0, 0.0], StopLineType.YIELD),
        StopLine("t", long_line, StopLineType.TRAFFIC_LIGHT),
        StopLine("far", box + [500.0, 0.0], StopLineType.STOP_SIGN),
    )
    scene = scene_of(specs, stop_lines=stops)
    ctx = map_context_from_table(table_of(MapContextBuilder(scene, CFG), np.array([[0.0, 0.0, 0.0]]), [0]), 0)
    assert ctx.control_kind.tolist() == [
        ControlKind.STOP_SIGN.value,
        ControlKind.YIELD_SIGN.value,
        ControlKind.STOP_LINE.value,
    ]
    seg = ctx.control_xy[0]
    assert sorted(seg[:, 1].tolist()) == pytest.approx([-3.0, 3.0], abs=1e-4)
    np.testing.assert_allclose(seg[:, 0], 10.25, atol=1e-4)
    assert sorted(ctx.control_xy[2][:, 1].tolist()) == pytest.approx([-28.0, 28.0], abs=1e-4)  # clipped


def test_polygons_are_clipped_and_kinded() -> None:
    specs = [LaneSpec("a", straight([-50.0, 0.0], [50.0, 0.0]))]
    crosswalk = np.array([[30.0, -4.0], [34.0, -4.0], [34.0, 4.0], [30.0, 4.0]])
    drivable = np.array([[-100.0, -6.0], [100.0, -6.0], [100.0, 6.0], [-100.0, 6.0]])
    scene = scene_of(specs, crosswalks=(crosswalk,), drivable_areas=(drivable, drivable + [1000.0, 0.0]))
    ctx = map_context_from_table(table_of(MapContextBuilder(scene, CFG), np.array([[0.0, 0.0, 0.0]]), [0]), 0)
    assert ctx.polygon_kind.tolist() == [PolygonKind.CROSSWALK.value, PolygonKind.DRIVABLE_AREA.value]
    np.testing.assert_allclose(ctx.polygon_xy[0], crosswalk, atol=1e-5)  # fully inside: unchanged
    da = ctx.polygon_xy[1]
    assert inside(da)
    assert da[:, 0].min() == pytest.approx(-16.0) and da[:, 0].max() == pytest.approx(40.0)


def test_scene_rejects_bad_polygons() -> None:
    with pytest.raises(ValueError, match="crosswalks"):
        scene_of([LaneSpec("a", straight([0.0, 0.0], [10.0, 0.0]))], crosswalks=(np.zeros((2, 2)),))


def test_empty_context_and_bad_row() -> None:
    e = empty_map_context()
    assert e.lane_xy == () and e.control_xy.shape == (0, 2, 2) and e.polygon_kind.shape == (0,)
    scene = scene_of([LaneSpec("a", straight([500.0, 0.0], [600.0, 0.0]))])
    table = table_of(MapContextBuilder(scene, CFG), np.array([[0.0, 0.0, 0.0]]), [0])
    ctx = map_context_from_table(table, 0)
    assert ctx.lane_xy == () and ctx.lane_ids == ()
    with pytest.raises(IndexError, match="row 1"):
        map_context_from_table(table, 1)


def test_rows_carry_the_context_and_it_contains_every_goal_path_start() -> None:
    scene = toy_scene(3, 3, num_agents=10, num_frames=12)
    frames, agents = np.nonzero(np.ones((12, 10), dtype=bool))
    f = compute_features(scene, frames, agents)
    batch = feature_rows(scene, f, [f"s{i}" for i in frames], "train", np.zeros(len(frames), bool))
    table = pa.Table.from_batches([batch]).slice(7)  # a slice: offsets must be handled
    m = map_context_batch(table)
    assert len(m.lane_offsets) == table.num_rows + 1
    goal_lanes = table.column("goal_lane_ids").to_pylist()
    map_lanes = table.column("map_lane_ids").to_pylist()
    checked = 0
    for row in range(table.num_rows):
        ctx = map_context_from_table(table, row)
        assert all(inside(x) for x in ctx.lane_xy)
        for path in goal_lanes[row]:
            assert path[0] in map_lanes[row]  # the lane the actor is on is in its map
            checked += 1
        lights = set(ctx.lane_light.tolist())
        assert lights <= {s.value for s in LightState}
    assert checked > 50
    # neighbours' past: relative to their current position; check against the tracks directly (toy frames are
    # 0.5 s apart, the history step)
    past = np.array(table.column("neighbors_past_xy").to_pylist(), dtype=np.float64)  # (R, K, 4, 2)
    past_ok = np.array(table.column("neighbors_past_valid").to_pylist(), dtype=bool)
    cur = np.array(table.column("neighbors_xy").to_pylist(), dtype=np.float64)
    nb_ok = np.array(table.column("neighbors_valid").to_pylist(), dtype=bool)
    pose = np.array(table.column("world_from_actor").to_pylist())
    frame = np.array(table.column("frame_index").to_pylist())
    tr = scene.tracks
    assert not past_ok[~nb_ok].any() and past_ok.any()
    compared = 0
    for r in range(table.num_rows):
        c, s_ = math.cos(pose[r, 2]), math.sin(pose[r, 2])
        for k in np.flatnonzero(nb_ok[r])[:3]:
            world = pose[r, :2] + [c * cur[r, k, 0] - s_ * cur[r, k, 1], s_ * cur[r, k, 0] + c * cur[r, k, 1]]
            d = np.hypot(tr.x[:, frame[r]] - world[0], tr.y[:, frame[r]] - world[1])
            a = int(np.argmin(d))
            for j in range(4):
                fr = frame[r] - 4 + j
                if not past_ok[r, k, j]:
                    continue
                dx, dy = tr.x[a, fr] - pose[r, 0], tr.y[a, fr] - pose[r, 1]
                local = np.array([c * dx + s_ * dy, -s_ * dx + c * dy])
                np.testing.assert_allclose(past[r, k, j] + cur[r, k], local, atol=2 * CFG.quantum_m)
                compared += 1
    assert compared > 20


def test_scenes_of_one_map_reuse_its_prepared_lanes_and_stop_lines() -> None:
    """Scenes sharing the reader's LaneGraph and stop-line tuple reuse the resampled lanes and stop segments
    (same arrays); each scene keeps its own lights; the columns equal those of a freshly prepared map."""
    from goalnet_data import map_context as mc

    specs = [
        LaneSpec("a", np.array([[-60.0, 0.0], [0.0, 1.0], [20.0, 8.0], [60.0, 9.0]]), successors=("b",)),
        LaneSpec("b", straight([60.0, 9.0], [90.0, 9.0])),
    ]
    graph = LaneGraph.from_specs(specs)
    stops = (StopLine("s", np.array([[10.0, -3.0], [10.5, -3.0], [10.5, 3.0], [10.0, 3.0]]), StopLineType.STOP_SIGN),)
    light_1 = TrafficLight("g1", [5.0, 1.0], ("a",), np.array([0]), np.array([1], np.int8))
    light_2 = TrafficLight("g2", [-5.0, 2.0], ("a",), np.array([0]), np.array([3], np.int8))
    tracks = lane_following_tracks(graph, 1, 4, seed=0)
    s1 = Scene("one", "m", tracks, graph, stop_lines=stops, traffic_lights=(light_1,))
    s2 = Scene("two", "m", tracks, graph, stop_lines=stops, traffic_lights=(light_2,))
    cfg = dataclasses.replace(CFG, lane_tolerance_m=0.05)
    b1, b2 = MapContextBuilder(s1, cfg), MapContextBuilder(s2, cfg)
    assert b2.points is b1.points and b2.offsets is b1.offsets  # resampled once for the map
    assert not b1.points.flags.writeable
    poses = np.array([[0.0, 0.0, 0.1], [30.0, 5.0, 0.3]])
    # a copy of the graph is another object: prepared afresh, with equal results
    fresh_graph = LaneGraph.from_specs(specs)
    fresh_scene = Scene("two", "m", tracks, fresh_graph, stop_lines=stops, traffic_lights=(light_2,))
    fresh = MapContextBuilder(fresh_scene, cfg)
    assert fresh.points is not b2.points
    np.testing.assert_array_equal(fresh.points, b2.points)
    expect = mc._resample_lanes_uncached(graph, cfg.lane_spacing_m, cfg.lane_tolerance_m)
    np.testing.assert_array_equal(b2.points, expect[0])
    np.testing.assert_array_equal(b2.offsets, expect[1])
    t2, t_fresh = table_of(b2, poses, [10, 10]), table_of(fresh, poses, [10, 10])
    assert t2.equals(t_fresh)
    # each scene's own light: scene one's control list holds g1 at (5, 1), scene two's g2 at (-5, 2)
    c1 = map_context_from_table(table_of(b1, poses[:1], [10]), 0)
    c2 = map_context_from_table(table_of(b2, poses[:1], [10]), 0)
    assert c1.control_kind.tolist() == c2.control_kind.tolist() == [ControlKind.STOP_SIGN.value,
                                                                     ControlKind.TRAFFIC_LIGHT.value]  # fmt: skip
    assert c1.control_xy[1, 0, 0] > 0 > c2.control_xy[1, 0, 0]
    assert dict(zip(c1.lane_ids, c1.lane_light.tolist(), strict=True))["a"] == LightState.RED.value
    assert dict(zip(c2.lane_ids, c2.lane_light.tolist(), strict=True))["a"] == LightState.GREEN.value


def _ipc_bytes(cols: dict[str, pa.Array]) -> bytes:
    table = pa.table(cols)
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as w:
        w.write_table(table)
    return bytes(sink.getvalue().to_pybytes())


@pytest.mark.parametrize("seed", range(4))
def test_lane_columns_equal_the_unfiltered_reference_byte_for_byte(seed: int) -> None:
    """The block prefilter and gathered lane ids against ``_lane_columns`` as it was (tests/map_context_reference)."""
    from map_context_reference import lane_columns_reference, polygon_columns_reference

    rng = np.random.default_rng(seed)
    scene = toy_scene(4, 3, num_agents=4, num_frames=6, seed=seed)
    name = {lid: f"{lid}-ü{'x' * (i % 7)}" for i, lid in enumerate(scene.lanes.lane_ids)}  # non-ASCII, varied lengths
    scene = dataclasses.replace(
        scene, lanes=LaneGraph.from_specs([LaneSpec(name[lid], scene.lanes.centerline(i))
                                           for i, lid in enumerate(scene.lanes.lane_ids)]),
        traffic_lights=tuple(dataclasses.replace(g, lane_ids=tuple(name[i] for i in g.lane_ids))
                             for g in scene.traffic_lights))  # fmt: skip
    bb = scene.lanes.bbox
    lo, hi = bb[:, :2].min(axis=0), bb[:, 2:].max(axis=0)
    star = np.array([[0, 0], [6, 1], [9, 9], [1, 5], [-7, 8], [-3, 0], [-8, -6]], float)  # concave
    polys = [star * rng.uniform(0.5, 3) + rng.uniform(lo, hi) for _ in range(25)]
    huge = np.array([[lo[0] - 100, lo[1] - 100], [hi[0] + 100, lo[1] - 100], [hi[0] + 100, hi[1] + 100],
                     [lo[0] - 100, hi[1] + 100]])  # fmt: skip
    scene = dataclasses.replace(scene, crosswalks=tuple(polys[:10]), drivable_areas=(*polys[10:], huge))
    assert scene.traffic_lights
    builder = MapContextBuilder(scene, CFG)
    n = 97
    poses = np.column_stack([rng.uniform(lo[0] - 80, hi[0] + 80, n), rng.uniform(lo[1] - 80, hi[1] + 80, n),
                             rng.uniform(-math.pi, math.pi, n)])  # fmt: skip
    reach = builder.reach_m
    poses[:4, :2] = [[bb[0, 2] + reach, bb[0, 1]], [bb[0, 0] - reach, bb[0, 3]], [lo[0] - 500, lo[1]],
                     [hi[0], hi[1] + reach + 1e-9]]  # exactly at / just past the reach of a lane box; far away
    poses[5] = poses[6]  # a repeated pose
    ts = rng.integers(0, 10**6, n)
    for pick in (np.arange(n), np.arange(1), np.array([2]), np.arange(0), rng.permutation(n)[:40]):
        p, t = poses[pick], ts[pick]
        got, want = builder._lane_columns(p, t), lane_columns_reference(builder, p, t)
        assert list(got) == list(want)
        assert _ipc_bytes(got) == _ipc_bytes(want)
        assert _ipc_bytes(builder._polygon_columns(p)) == _ipc_bytes(polygon_columns_reference(builder, p))
    with_nan = poses[:10].copy()
    with_nan[3] = np.nan  # a non-finite row drops out of its own window only
    got, want = builder._lane_columns(with_nan, ts[:10]), lane_columns_reference(builder, with_nan, ts[:10])
    assert _ipc_bytes(got) == _ipc_bytes(want)
    assert len(got["map_lane_ids"][0]) > 0 or len(got["map_lane_ids"][1]) > 0


def test_take_strings_equals_string_array() -> None:
    from goalnet_data.shards.tensors import encode_strings, string_array, take_strings

    words = ["", "a", "ü-é", "中文", "x" * 300, "a"]
    data, off = encode_strings(words)
    for index in ([], [0], [1, 1, 4, 0, 3, 5, 2], list(range(len(words)))[::-1]):
        got, want = take_strings(data, off, np.array(index, dtype=np.int64)), string_array([words[i] for i in index])
        assert got.equals(want) and [b.to_pybytes() if b else None for b in got.buffers()] == [
            b.to_pybytes() if b else None for b in want.buffers()
        ]
