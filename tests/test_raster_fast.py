"""The single-pass painting of :func:`goalnet_data.raster.path_rasters` equals main's (tests/raster_reference.py)
byte for byte: random scenes, points on cell edges, -0.0, paths leaving the grid, no paths, NaN speeds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from raster_reference import path_rasters as reference_rasters

from goalnet_data.config import RasterConfig
from goalnet_data.goals import GoalPaths
from goalnet_data.map import LaneGraph, LaneSpec, LightState, StopLine, StopLineType, TrafficLight
from goalnet_data.map.builders import straight
from goalnet_data.raster import Neighbors, SceneControls, path_rasters

N_LANES = 6


def _graph() -> LaneGraph:
    specs = [LaneSpec(f"l{i}", straight([0.0, 10.0 * i], [50.0, 10.0 * i])) for i in range(N_LANES)]
    return LaneGraph.from_specs(specs)


def _paths(rng: np.random.Generator, counts: list[int], n_points: int, spacing: float, grid: bool) -> GoalPaths:
    """Random goal paths of len(counts) actors (a random walk, or axis-aligned on integer metres with ``grid``)."""
    n_paths = sum(counts)
    if grid:  # straight along +x or +y from integer starts: projections land exactly on cell edges
        start = rng.integers(-20, 20, size=(n_paths, 1, 2)).astype(float)
        axis = rng.integers(0, 2, size=n_paths)
        step = np.zeros((n_paths, n_points, 2))
        step[np.arange(n_paths), :, axis] = spacing
        step[:, 0] = 0.0
        pts = start + np.cumsum(step, axis=1)
        pts[pts == 0.0] = -0.0  # signed zeros in the input
    else:
        heading = np.cumsum(rng.normal(0.0, 0.15, size=(n_paths, n_points)), axis=1) + rng.uniform(-3, 3, (n_paths, 1))
        step = spacing * np.stack([np.cos(heading), np.sin(heading)], axis=-1)
        step[:, 0] = rng.uniform(-30, 30, size=(n_paths, 2))
        pts = np.cumsum(step, axis=1)
    n_valid = rng.integers(2, n_points + 1, size=n_paths)
    n_valid[rng.random(n_paths) < 0.5] = n_points  # most paths full length
    valid = np.arange(n_points)[None, :] < n_valid[:, None]
    actor = np.repeat(np.arange(len(counts)), counts).astype(np.int64)
    n_lanes = rng.integers(1, 5, size=n_paths)
    lane_offsets = np.concatenate([[0], np.cumsum(n_lanes)]).astype(np.int64)
    lane_index = rng.integers(0, N_LANES, size=int(lane_offsets[-1])).astype(np.int64)
    lane_start = np.concatenate([np.zeros(0)] + [np.sort(rng.uniform(-5, 90, size=k)) for k in n_lanes])
    lane_start[lane_offsets[:-1]] = -rng.uniform(0, 5, size=n_paths)
    if grid:
        lane_start = np.round(lane_start)  # lights drawn on integer along-track: cell edges
    return GoalPaths(
        points=pts,
        valid=valid,
        length_m=(n_valid - 1) * spacing + rng.uniform(0, spacing, n_paths),
        actor=actor,
        path_offsets=np.concatenate([[0], np.cumsum(counts)]).astype(np.int64),
        lane_offsets=lane_offsets,
        lane_index=lane_index,
        lane_start_m=lane_start,
        spacing_m=spacing,
        capped=np.zeros(len(counts), dtype=bool),
    )


def _neighbors(rng: np.random.Generator, paths: GoalPaths, k: int, grid: bool) -> Neighbors:
    """Neighbours near each actor's first path, some exactly on cell edges, some NaN speeds, empty slots."""
    n_actors = len(paths.path_offsets) - 1
    first = paths.points[np.minimum(paths.path_offsets[:-1], paths.num_paths - 1)]  # (A, L, 2)
    at = first[np.arange(n_actors)[:, None], rng.integers(0, first.shape[1], size=(n_actors, k))]
    if grid:
        xy = at + rng.integers(-3, 4, size=(n_actors, k, 2)) * 0.5
        yaw = rng.choice([0.0, -0.0, math.pi / 2, math.pi, -math.pi / 2], size=(n_actors, k))
        length = rng.choice([2.0, 4.0, 5.0], size=(n_actors, k))
        width = rng.choice([1.0, 2.0], size=(n_actors, k))
    else:
        xy = at + rng.normal(0.0, 3.0, size=(n_actors, k, 2))
        yaw = rng.uniform(-math.pi, math.pi, size=(n_actors, k))
        length = rng.uniform(0.5, 12.0, size=(n_actors, k))
        width = rng.uniform(0.5, 3.0, size=(n_actors, k))
    speed = rng.uniform(0.0, 20.0, size=(n_actors, k))
    speed[rng.random((n_actors, k)) < 0.05] = np.nan
    speed[rng.random((n_actors, k)) < 0.05] = -0.0
    valid = rng.random((n_actors, k)) < 0.8
    far = rng.random((n_actors, k)) < 0.1  # far away: prefiltered
    xy[far] += 500.0
    return Neighbors(xy=xy, yaw=yaw, speed=speed, length=length, width=width, valid=valid)


def _controls(rng: np.random.Generator, paths: GoalPaths, graph: LaneGraph, grid: bool) -> SceneControls:
    near = paths.points[rng.integers(0, paths.num_paths, size=6), rng.integers(0, paths.points.shape[1], size=6)]
    stops = []
    for i, c in enumerate(near):
        if grid:
            poly = np.round(c) + np.array([[0.0, -2.0], [1.0, -2.0], [1.0, 0.0], [0.0, 0.0]])
        else:
            poly = c + rng.normal(0.0, 2.0, size=(int(rng.integers(2, 6)), 2))
        kind = [StopLineType.STOP_SIGN, StopLineType.YIELD, StopLineType.PED_CROSSING][i % 3]
        stops.append(StopLine(f"s{i}", poly, kind))
    ts = np.array([0, 10, 20], dtype=np.int64)
    lights = []
    for i in range(5):
        states = rng.choice([s.value for s in LightState], size=3).astype(np.int8)
        lanes = tuple(f"l{j}" for j in rng.choice(N_LANES, size=int(rng.integers(0, 3)), replace=False))
        pos = near[i % len(near)] + (rng.integers(-4, 5, size=2) if grid else rng.normal(0.0, 4.0, size=2))
        lights.append(TrafficLight(f"g{i}", np.asarray(pos, dtype=float), lanes, ts, states))
    return SceneControls.build(graph, stops, lights)


def _assert_same(*args: object, config: RasterConfig | None = None) -> np.ndarray:
    got = path_rasters(*args, config=config)  # type: ignore[arg-type]
    want = reference_rasters(*args, config=config)  # type: ignore[arg-type]
    assert got.dtype == want.dtype and got.shape == want.shape
    assert got.tobytes() == want.tobytes()  # byte for byte: NaN, signed zeros and float32 rounding included
    return got


@pytest.mark.filterwarnings("ignore:invalid value encountered in maximum")  # the NaN speeds
@pytest.mark.parametrize("seed", range(12))
def test_equal_to_the_reference_on_random_and_grid_aligned_scenes(seed: int) -> None:
    rng = np.random.default_rng(seed)
    grid = seed % 2 == 1
    graph = _graph()
    counts = [int(c) for c in rng.integers(0, 9, size=int(rng.integers(1, 7)))]
    if sum(counts) == 0:
        counts[0] = 1
    spacing = [1.0, 0.5, 0.7, 2.0][seed % 4]
    paths = _paths(rng, counts, int(rng.integers(2, 100)), spacing, grid)
    nb = _neighbors(rng, paths, int(rng.integers(1, 21)), grid)
    ctrl = _controls(rng, paths, graph, grid)
    ts = rng.choice([0, 5, 10, 25], size=len(counts)).astype(np.int64)
    r = _assert_same(paths, nb, ctrl, ts)
    assert r[:, 1].any() or not nb.valid.any() or seed % 4 == 3  # the neighbour channels are exercised
    cfg = RasterConfig(cell_size_m=0.5, along_cells=30, cross_cells=6)
    _assert_same(paths, nb, ctrl, 0, config=cfg)


def test_equal_on_no_paths_and_no_controls() -> None:
    rng = np.random.default_rng(0)
    graph = _graph()
    paths = _paths(rng, [0, 0], 10, 1.0, False)
    nb = _neighbors(rng, _paths(rng, [1, 1], 10, 1.0, False), 3, False)
    r = _assert_same(paths, nb, SceneControls.build(graph, [], []), 0)
    assert r.shape == (0, 8, 80, 4)
    one = _paths(rng, [1], 2, 1.0, True)  # a two-point path, the rest of the raster past its end
    _assert_same(one, _neighbors(rng, one, 4, True), SceneControls.build(graph, [], []), 0)


@pytest.mark.filterwarnings("ignore:invalid value encountered in maximum")  # the NaN speeds
@pytest.mark.parametrize("seed", range(4))
def test_large_rasters_from_an_anonymous_mmap_equal_the_reference(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    import goalnet_data.raster as raster_mod

    monkeypatch.setattr(raster_mod, "_MMAP_BYTES", 1)  # every raster from the mmap (otherwise only >= 4 MiB ones)
    rng = np.random.default_rng(100 + seed)
    graph = _graph()
    paths = _paths(rng, [int(c) for c in rng.integers(1, 9, size=4)], int(rng.integers(2, 100)), 1.0, seed % 2 == 1)
    r = _assert_same(paths, _neighbors(rng, paths, 8, seed % 2 == 1), _controls(rng, paths, graph, seed % 2 == 1), 5)
    assert r.base is not None  # it came from the mmap (np.zeros owns its data: base None)
    assert r.flags.writeable and r.flags.c_contiguous and r.dtype == np.float32
    r[0, 0, 0, 0] = 7.0  # writable, and a copy (what the rows take) is an ordinary array
    assert np.array(r, copy=True)[0, 0, 0, 0] == 7.0


@pytest.mark.filterwarnings("ignore:invalid value encountered in maximum")  # the NaN speeds
@pytest.mark.parametrize("seed", range(6))
def test_prepared_paths_give_the_same_rasters(seed: int) -> None:
    from goalnet_data.geometry.frenet import prepare_paths

    rng = np.random.default_rng(200 + seed)
    grid = seed % 2 == 0
    graph = _graph()
    paths = _paths(rng, [int(c) for c in rng.integers(1, 7, size=3)], int(rng.integers(2, 90)), 1.0, grid)
    nb, ctrl = _neighbors(rng, paths, 12, grid), _controls(rng, paths, graph, grid)
    want = _assert_same(paths, nb, ctrl, 10)
    got = path_rasters(paths, nb, ctrl, 10, prepared=prepare_paths(paths.points, paths.valid))
    assert got.tobytes() == want.tobytes()
