"""Path-relative rasters (App. A.2): cell layout and each channel's encoding."""

from __future__ import annotations

import math

import numpy as np
import pytest

from goalnet_data.goals import propose_goals
from goalnet_data.map import LaneGraph, LaneSpec, LightState, StopLine, StopLineType, TrafficLight
from goalnet_data.map.builders import arc, straight
from goalnet_data.raster import Neighbors, RasterChannel, SceneControls, path_rasters


def neighbors(rows: list[tuple[float, float, float, float, float, float]]) -> Neighbors:
    """One target actor with neighbours given as (x, y, yaw, length, width, speed)."""
    a = np.array(rows, dtype=float).reshape(1, -1, 6)
    return Neighbors(
        xy=a[..., :2],
        yaw=a[..., 2],
        length=a[..., 3],
        width=a[..., 4],
        speed=a[..., 5],
        valid=np.ones(a.shape[:2], dtype=bool),
    )


def no_neighbors() -> Neighbors:
    z = np.zeros((1, 1))
    return Neighbors(np.zeros((1, 1, 2)), z, z, z, z, np.zeros((1, 1), dtype=bool))


def straight_setup(lanes: list[LaneSpec] | None = None):  # type: ignore[no-untyped-def]
    graph = LaneGraph.from_specs(lanes or [LaneSpec("a", straight([0.0, 0.0], [200.0, 0.0]))])
    paths, _ = propose_goals(graph, np.array([[10.0, 0.0]]), np.zeros(1))
    return graph, paths


def cells(raster: np.ndarray, channel: RasterChannel) -> set[tuple[int, int]]:
    return {(int(j), int(k)) for j, k in zip(*np.nonzero(raster[0, channel]), strict=True)}


def test_shape_dtype_and_empty() -> None:
    graph, paths = straight_setup()
    r = path_rasters(paths, no_neighbors(), SceneControls.build(graph, [], []), 0)
    assert r.shape == (1, 8, 80, 4) and r.dtype == np.float32
    assert not r.any()  # straight path, nothing around


def test_neighbour_box_occupancy_and_speed() -> None:
    graph, paths = straight_setup()
    nb = neighbors(
        [
            (20.0, 0.5, 0.0, 4.5, 1.9, 7.0),  # a = 10, c = 0.5: along [7.75, 12.25], cross [-0.45, 1.45]
            (50.0, -1.0, math.pi / 2, 4.0, 2.0, 3.0),  # across the path: along [39, 41], cross [-3, 1]
            (30.0, 5.0, 0.0, 4.5, 1.9, 9.0),  # 5 m to the left: outside
            (91.0, 0.0, 0.0, 4.5, 1.9, 2.0),  # past the last sample (79 m): a = 81, reaches cells 78-79
            (95.0, 0.0, 0.0, 4.5, 1.9, 2.0),  # a = 85: fully past the raster
        ]
    )
    r = path_rasters(paths, nb, SceneControls.build(graph, [], []), 0)
    occ = cells(r, RasterChannel.ACTOR_OCCUPANCY)
    first = {(j, k) for j in range(7, 13) for k in (1, 2, 3)}
    second = {(j, k) for j in range(39, 42) for k in (0, 1, 2, 3)}
    third = {(j, k) for j in (78, 79) for k in (1, 2)}
    assert occ == first | second | third
    assert r[0, RasterChannel.ACTOR_SPEED, 10, 2] == pytest.approx(7.0)
    assert r[0, RasterChannel.ACTOR_SPEED, 40, 0] == pytest.approx(3.0)
    assert set(zip(*np.nonzero(r[0, RasterChannel.ACTOR_SPEED]), strict=True)) == occ
    assert r[0, RasterChannel.ACTOR_OCCUPANCY].max() == 1.0


def test_stop_and_yield_lines() -> None:
    graph, paths = straight_setup()
    stop = StopLine("s", np.array([[40.2, -3.5], [40.8, -3.5], [40.8, -0.2], [40.2, -0.2]]), StopLineType.STOP_SIGN)
    yld = StopLine("y", np.array([[60.0, 0.5], [61.5, 0.5], [61.5, 1.5]]), StopLineType.YIELD)
    ped = StopLine("p", np.array([[70.0, -1.0], [71.0, -1.0], [71.0, 1.0]]), StopLineType.PED_CROSSING)
    far = StopLine("f", np.array([[40.0, 30.0], [41.0, 30.0], [41.0, 31.0]]), StopLineType.STOP_SIGN)
    r = path_rasters(paths, no_neighbors(), SceneControls.build(graph, [stop, yld, ped, far], []), 0)
    assert cells(r, RasterChannel.STOP_SIGN) == {(30, 0), (30, 1)}
    assert cells(r, RasterChannel.YIELD_SIGN) == {(50, 2), (51, 2), (50, 3), (51, 3)}
    assert r[0, RasterChannel.STOP_SIGN].sum() == 2  # PED_CROSSING and the far stop line are not drawn


@pytest.mark.parametrize(
    ("state", "channel"),
    [
        (LightState.GREEN, RasterChannel.GREEN_LIGHT),
        (LightState.RED, RasterChannel.RED_LIGHT),
        (LightState.YELLOW, RasterChannel.OTHER_LIGHT),
        (None, RasterChannel.OTHER_LIGHT),  # no state reports: UNKNOWN
    ],
)
def test_lights_drawn_where_the_path_enters_the_controlled_lane(
    state: LightState | None, channel: RasterChannel
) -> None:
    lanes = [
        LaneSpec("a", straight([0.0, 0.0], [50.0, 0.0]), ("b",)),
        LaneSpec("b", straight([50.0, 0.0], [200.0, 0.0])),
    ]
    graph, paths = straight_setup(lanes)
    ts = np.array([0]) if state is not None else np.zeros(0, np.int64)
    st = np.array([state.value]) if state is not None else np.zeros(0, np.int8)
    light = TrafficLight("l", [50.0, -4.0], ("b",), ts, st)
    own = TrafficLight("own", [10.0, -4.0], ("a",), ts, st)  # controls the lane the actor is in: passed
    free = TrafficLight("free", [30.0, 6.0], (), ts, st)  # no lanes: where it projects (a = 20)
    r = path_rasters(paths, no_neighbors(), SceneControls.build(graph, [], [light, own, free]), 5)
    assert cells(r, channel) == {(40, k) for k in range(4)} | {(20, k) for k in range(4)}
    others = [
        c for c in (RasterChannel.GREEN_LIGHT, RasterChannel.RED_LIGHT, RasterChannel.OTHER_LIGHT) if c != channel
    ]
    assert not r[0, others].any()


def test_curvature_channel() -> None:
    radius = 30.0
    graph = LaneGraph.from_specs([LaneSpec("c", arc([0.0, 0.0], radius, -math.pi / 2, math.pi, spacing_m=0.5))])
    paths, _ = propose_goals(graph, np.array([[0.0, -radius]]), np.zeros(1))
    r = path_rasters(paths, no_neighbors(), SceneControls.build(graph, [], []), 0)
    kappa = r[0, RasterChannel.CURVATURE]
    np.testing.assert_allclose(kappa[1:70], 1.0 / radius, rtol=0.02)
    assert (kappa[:, 0] == kappa[:, 3]).all()


def test_near_neighbour_projection_equals_one_projection_per_neighbour() -> None:
    from goalnet_data.geometry.frenet import path_from_world, path_from_world_masked

    rng = np.random.default_rng(3)
    n_p, n_k, n_l = 7, 9, 30
    pts = np.cumsum(rng.uniform(0.5, 1.5, size=(n_p, n_l, 2)), axis=1)
    valid = np.arange(n_l)[None, :] < rng.integers(2, n_l + 1, size=n_p)[:, None]
    nb_xy = pts[:, :1] + rng.uniform(-5, 25, size=(n_p, n_k, 2))
    near = rng.random((n_p, n_k)) < 0.4
    near[2] = False  # a path without near neighbours
    near[4] = [True] + [False] * (n_k - 1)  # and one with a single one
    a, c, seg = path_from_world_masked(nb_xy, near, pts, valid, extend_ends=True)
    p_idx, k_idx = np.nonzero(near)
    assert len(a) == len(p_idx)
    for i, (p, k) in enumerate(zip(p_idx.tolist(), k_idx.tolist(), strict=True)):
        ref = path_from_world(nb_xy[p, k][None], pts[p], valid[p], extend_ends=True)
        assert seg[i] == ref.segment[0]
        assert a[i] == pytest.approx(ref.along_m[0], abs=1e-9) and c[i] == pytest.approx(ref.cross_m[0], abs=1e-9)
