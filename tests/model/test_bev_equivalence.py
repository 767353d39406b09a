"""The vectorised map BEV raster draws exactly what the first implementation drew (``bev_reference``), bit for bit.

Rows: the synthetic pipeline's (toy shards), hand-built rows around a scene with every map element (stop line,
light, crosswalk, bike lane) at random poses with random overlapping neighbours and gappy histories, several
raster geometries, adversarial values (NaN, huge, degenerate), and real nuScenes-mini rows when present.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from bev_reference import reference_map_bev_rasters

from goalnet_data.config import MapContextConfig
from goalnet_data.map import LaneGraph, LaneSpec, LaneType, LightState, StopLine, StopLineType, TrafficLight
from goalnet_data.map.builders import straight
from goalnet_data.map_context import MapContextBuilder
from goalnet_data.scene.scene import Scene
from goalnet_data.shards import schema as S
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.shards.tensors import fixed_tensor
from goalnet_data.testing import lane_following_tracks
from goalnet_model.bev import map_bev_rasters
from goalnet_model.config import BevChannel, BevConfig

K, H = S.NEIGHBORS, S.HISTORY_POINTS
GEOMETRIES = (
    BevConfig(),
    BevConfig(size_px=32, resolution_m=0.5, ahead_m=12.0),
    BevConfig(size_px=40, resolution_m=0.3, ahead_m=6.0),
    BevConfig(size_px=64, resolution_m=1.5, ahead_m=96.0),
)


def assert_same(cfg: BevConfig, table: pa.Table) -> None:
    new = map_bev_rasters(cfg, table)
    old = reference_map_bev_rasters(cfg, table)
    assert new.shape == old.shape and new.dtype == old.dtype == np.float32
    differ = new.view(np.uint32) != old.view(np.uint32)  # bit for bit (-0.0 and NaN included)
    if differ.any():
        rows, channels = np.nonzero(differ.any(axis=(2, 3)))
        names = sorted({BevChannel(int(c)).name for c in channels})
        pytest.fail(f"{int(differ.sum())} pixels differ, rows {sorted(set(rows.tolist()))[:8]}, channels {names}")


def scene() -> Scene:
    specs = [
        LaneSpec("ahead", straight([-60.0, 0.0], [0.0, 0.0]), successors=("cross",)),
        LaneSpec("cross", straight([0.0, 0.0], [60.0, 0.0])),
        LaneSpec("oncoming", straight([60.0, 4.0], [-60.0, 4.0])),
        LaneSpec("bike", straight([-60.0, -8.0], [60.0, -8.0]), lane_type=LaneType.BIKE),
        LaneSpec("bus", straight([-3.0, -40.0], [-3.0, 40.0]), lane_type=LaneType.BUS, is_intersection=True),
    ]
    graph = LaneGraph.from_specs(specs)
    stops = (
        StopLine("stop", np.array([[10.0, -3.0], [10.2, -3.0], [10.2, 3.0], [10.0, 3.0]]), StopLineType.STOP_SIGN),
        StopLine("yield", np.array([[-9.0, 2.0], [-9.2, 2.0], [-9.2, 6.0], [-9.0, 6.0]]), StopLineType.YIELD),
        StopLine("tl", np.array([[4.0, -9.0], [4.0, -7.0], [4.3, -7.0]]), StopLineType.TRAFFIC_LIGHT),
    )
    lights = (
        TrafficLight("red", [0.0, -6.0], ("cross",), np.array([0]), np.array([LightState.RED.value], np.int8)),
        TrafficLight("green", [2.0, 7.0], ("oncoming",), np.array([0]), np.array([LightState.GREEN.value], np.int8)),
        TrafficLight("amber", [-4.0, 9.0], ("bus",), np.array([0]), np.array([LightState.YELLOW.value], np.int8)),
    )
    crosswalks = (
        np.array([[20.0, -10.0], [23.0, -10.0], [23.0, 10.0], [20.0, 10.0]]),
        np.array([[-15.0, -2.0], [-12.0, 5.0], [-18.0, 9.0]]),
    )
    drivable = (np.array([[-30.0, -12.0], [30.0, -12.0], [30.0, 12.0], [-30.0, 12.0]]),)
    tracks = lane_following_tracks(graph, 1, 2, seed=0)
    return Scene("bev", "bev", tracks, graph, stops, lights, crosswalks=crosswalks, drivable_areas=drivable)


def random_rows(seed: int, n_rows: int = 48) -> pa.Table:
    """Rows at random poses around :func:`scene` with random neighbours (overlapping, off-image, rotated)."""
    rng = np.random.default_rng(seed)
    poses = np.column_stack([rng.uniform(-25, 25, n_rows), rng.uniform(-15, 15, n_rows), rng.uniform(-4, 4, n_rows)])
    cols = MapContextBuilder(scene(), MapContextConfig()).columns(poses, [0] * n_rows)
    nb_xy = rng.uniform(-40, 45, (n_rows, K, 2)).astype(np.float32)
    nb_xy[:, :4] = rng.uniform(-3, 3, (n_rows, 4, 2))  # a cluster of overlapping boxes near the actor
    nb_yaw = rng.uniform(-7, 7, (n_rows, K)).astype(np.float32)
    nb_size = np.stack([rng.uniform(0.0, 18.0, (n_rows, K)), rng.uniform(0.0, 3.5, (n_rows, K))], axis=-1)
    nb_speed = rng.uniform(0, 30, (n_rows, K)).astype(np.float32)
    nb_ok = rng.random((n_rows, K)) < 0.8
    past = np.cumsum(rng.normal(0, 1.5, (n_rows, K, H - 1, 2)), axis=2).astype(np.float32)
    past_ok = (rng.random((n_rows, K, H - 1)) < 0.8) & nb_ok[:, :, None]  # all False in an unfilled slot
    hist = np.cumsum(rng.normal(0, 2.0, (n_rows, H, 2)), axis=1).astype(np.float32)
    hist_ok = rng.random((n_rows, H)) < 0.8
    cols.update(
        {
            "neighbors_xy": fixed_tensor(nb_xy, pa.float32()),
            "neighbors_yaw": fixed_tensor(nb_yaw, pa.float32()),
            "neighbors_size": fixed_tensor(nb_size.astype(np.float32), pa.float32()),
            "neighbors_speed": fixed_tensor(nb_speed, pa.float32()),
            "neighbors_valid": fixed_tensor(nb_ok, pa.bool_()),
            "neighbors_past_xy": fixed_tensor(past, pa.float32()),
            "neighbors_past_valid": fixed_tensor(past_ok, pa.bool_()),
            "history_xy": fixed_tensor(hist, pa.float32()),
            "history_valid": fixed_tensor(hist_ok, pa.bool_()),
            "length_m": pa.array(rng.uniform(0.0, 12.0, n_rows).astype(np.float32)),
            "width_m": pa.array(rng.uniform(0.0, 3.0, n_rows).astype(np.float32)),
        }
    )
    return pa.table(cols)


def test_the_hand_scene_draws_every_channel() -> None:
    """The random rows exercise every channel (else the equivalence below would prove little)."""
    img = map_bev_rasters(BevConfig(), random_rows(0))
    drawn = {BevChannel(c).name for c in np.flatnonzero(img.any(axis=(0, 2, 3)))}
    assert drawn == {c.name for c in BevChannel}


@pytest.mark.parametrize("cfg", GEOMETRIES, ids=lambda c: f"{c.size_px}px-{c.resolution_m}m-{c.ahead_m}m")
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_rows_match_the_first_implementation(cfg: BevConfig, seed: int) -> None:
    assert_same(cfg, random_rows(seed))


def test_toy_pipeline_rows_match_the_first_implementation(toy_shards: Path) -> None:
    table = open_dataset(str(toy_shards)).read_all()
    for start in range(0, table.num_rows, 400):  # whole batches of several sizes, incl. a single row
        assert_same(BevConfig(), table.slice(start, 400))
    assert_same(BevConfig(), table.slice(7, 1))
    assert_same(GEOMETRIES[1], table.slice(0, 300))


def test_empty_and_degenerate_rows() -> None:
    rows = random_rows(3, n_rows=8)
    assert_same(BevConfig(), rows.slice(0, 0))
    assert map_bev_rasters(BevConfig(), rows.slice(0, 0)).shape == (0, len(BevChannel), 48, 48)
    none_valid = _with(rows, "neighbors_valid", np.zeros((8, K), bool))
    assert_same(BevConfig(), none_valid)


def _with(table: pa.Table, name: str, values: np.ndarray) -> pa.Table:
    dtype = pa.bool_() if values.dtype == bool else pa.float32()
    arr = fixed_tensor(values, dtype) if values.ndim > 1 else pa.array(values, type=dtype)
    return table.set_column(table.schema.get_field_index(name), name, arr)


def test_non_finite_and_huge_values_are_skipped_not_a_crash() -> None:
    """NaN / inf / 1e30 neighbours, histories and sizes draw nothing of their own; the rest is unchanged."""
    base = random_rows(4, n_rows=6)
    clean = map_bev_rasters(BevConfig(), base)
    nb_xy = np.asarray(base.column("neighbors_xy").combine_chunks().flatten().flatten()).reshape(6, K, 2).copy()
    nb_size = np.asarray(base.column("neighbors_size").combine_chunks().flatten().flatten()).reshape(6, K, 2).copy()
    nb_ok = np.zeros((6, K), bool)
    nb_ok[:, :3] = True
    nb_xy[:, 1] = [np.nan, 0.0]
    nb_size[:, 2] = [1e30, 2.0]
    nb_xy[:, 2] = [np.inf, 1.0]
    hist = np.full((6, H, 2), np.nan, np.float32)
    bad = _with(_with(_with(_with(base, "neighbors_xy", nb_xy), "neighbors_size", nb_size), "neighbors_valid", nb_ok),
                "history_xy", hist)  # fmt: skip
    bad = _with(bad, "neighbors_past_valid", np.zeros((6, K, H - 1), bool))
    img = map_bev_rasters(BevConfig(), bad)
    assert np.isfinite(img).all()
    map_channels = [c for c in BevChannel if c < BevChannel.NEIGHBOR_BOX]
    assert np.array_equal(img[:, map_channels], clean[:, map_channels])
    assert not img[:, BevChannel.ACTOR_HISTORY].any()
    only_first = _with(bad, "neighbors_valid", np.eye(K, dtype=bool)[np.zeros(6, int)])
    first = map_bev_rasters(BevConfig(), only_first)
    # the NaN and the far-off huge neighbour add nothing to the one finite neighbour's box
    assert np.array_equal(img[:, BevChannel.NEIGHBOR_BOX], first[:, BevChannel.NEIGHBOR_BOX])
    assert first[:, BevChannel.NEIGHBOR_BOX].any()


def test_a_box_larger_than_the_image_covers_it() -> None:
    rows = random_rows(5, n_rows=2)
    xy = np.zeros((2, K, 2), np.float32)
    size = np.full((2, K, 2), 90.0, np.float32)  # centred on the actor, larger than any image below
    ok = np.zeros((2, K), bool)
    ok[:, 0] = True
    rows = _with(_with(_with(rows, "neighbors_xy", xy), "neighbors_size", size), "neighbors_valid", ok)
    rows = _with(rows, "neighbors_yaw", np.full((2, K), 0.4, np.float32))
    rows = _with(rows, "neighbors_past_valid", np.repeat(ok[:, :, None], H - 1, axis=2))
    assert_same(BevConfig(), rows)
    for cfg in GEOMETRIES[:3]:  # cut to what can reach the small images, it still covers all of each
        assert map_bev_rasters(cfg, rows)[:, BevChannel.NEIGHBOR_BOX].all()


def test_each_row_is_drawn_on_its_own() -> None:
    """A row's raster does not depend on the batch it comes in, and an unfilled slot draws nothing (even with
    stray past flags, which the schema forbids: the first implementation drew them when another row had a
    neighbour)."""
    rows = random_rows(6, n_rows=10)
    whole = map_bev_rasters(BevConfig(), rows)
    for i in range(10):
        assert np.array_equal(whole[i], map_bev_rasters(BevConfig(), rows.slice(i, 1))[0])
    stray = _with(rows, "neighbors_valid", np.zeros((10, K), bool))
    stray = _with(stray, "neighbors_past_valid", np.ones((10, K, H - 1), bool))
    img = map_bev_rasters(BevConfig(), stray)
    actor = [BevChannel.NEIGHBOR_BOX, BevChannel.NEIGHBOR_SPEED, BevChannel.NEIGHBOR_HISTORY]
    assert not img[:, actor].any()


@pytest.mark.realdata
def test_real_nuscenes_mini_rows_match_the_first_implementation(tmp_path: Path) -> None:
    """Every mini_val row of the real nuScenes-mini copy (skipped when ../shared/realdata is absent)."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "sources" / "nuscenes"))
    from nuscenes_paths import REALDATA_MINI, has_realdata

    if not has_realdata():
        pytest.skip(f"nuScenes-mini not found at {REALDATA_MINI}")
    from goalnet_data.pipeline.build import build_dataset
    from goalnet_data.pipeline.config import load_pipeline
    from goalnet_data.sources.nuscenes.build_source import NuScenesSource

    out = tmp_path / "mini_val"
    build_dataset(NuScenesSource(REALDATA_MINI, "v1.0-mini", "mini_val"), out, load_pipeline(None), workers=1)
    table = open_dataset(str(out)).read_all()
    assert table.num_rows > 500
    for start in range(0, table.num_rows, 512):
        assert_same(BevConfig(), table.slice(start, 512))


def _with_polygons(table: pa.Table, polygons: list[list[np.ndarray]], kinds: list[list[int]]) -> pa.Table:
    """``table`` with each row's map polygons replaced (actor-frame vertices)."""
    xy_type = table.schema.field("map_polygon_xy").type
    kind_type = table.schema.field("map_polygon_kind").type
    xy = pa.array([[p.astype(np.float32).tolist() for p in row] for row in polygons], type=xy_type)
    kind = pa.array(kinds, type=kind_type)
    table = table.set_column(table.schema.get_field_index("map_polygon_xy"), "map_polygon_xy", xy)
    return table.set_column(table.schema.get_field_index("map_polygon_kind"), "map_polygon_kind", kind)


def test_polygons_off_near_across_and_around_the_image() -> None:
    """Polygons whose vertices all lie beyond one side are skipped (they draw nothing); polygons just off a side,
    across the image (vertices beyond two opposite sides), around it or crossing a corner are drawn as opencv
    draws them, for every geometry."""
    for cfg in GEOMETRIES:
        top, bottom = cfg.ahead_m, cfg.ahead_m - cfg.size_px * cfg.resolution_m  # actor-frame x of the image edges
        left = cfg.size_px / 2 * cfg.resolution_m  # +y
        res = cfg.resolution_m

        def box(x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
            return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])

        far, near = 10 * res, 1.5 * res
        cases = [
            box(top + far, top + 3 * far, -left, left),  # beyond the top: skipped
            box(bottom - 3 * far, bottom - far, -left, left),  # beyond the bottom
            box(bottom, top, left + far, left + 2 * far),  # beyond the left
            box(bottom, top, -left - 2 * far, -left - far),  # beyond the right
            box(top + near, top + far, -left, left),  # just beyond the top: handed to opencv
            box(bottom - far, top + far, -3.0 * res, 3.0 * res),  # across, vertices beyond top and bottom only
            box(bottom - far, top + far, -left - far, left + far),  # around the whole image
            box(top - 3 * res, top + far, left - 3 * res, left + far),  # across the top-left corner
            np.array([[top + far, 0.0], [bottom - far, 0.5 * res], [bottom - far, -0.5 * res]]),  # a sliver across
        ]
        rows = random_rows(7, n_rows=len(cases) + 1)
        polygons = [[c] for c in cases] + [cases]  # one per row, and all of them in the last row
        kinds = [[1] for _ in cases] + [[0, 1] * (len(cases) // 2) + [1]]
        table = _with_polygons(rows, polygons, kinds)
        assert_same(cfg, table)
        img = map_bev_rasters(cfg, table)
        drawn = img[:, BevChannel.DRIVABLE_AREA].any(axis=(1, 2))
        assert not drawn[:4].any() and drawn[5 : len(cases)].all()
