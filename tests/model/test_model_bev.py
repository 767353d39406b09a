"""The baselines' map BEV raster (App. B.2): every channel drawn from hand-built rows, boxes against an oracle."""

from __future__ import annotations

import math

import numpy as np
import pyarrow as pa
import pytest

from goalnet_data.config import MapContextConfig
from goalnet_data.map import LaneGraph, LaneSpec, LaneType, LightState, StopLine, StopLineType, TrafficLight
from goalnet_data.map.builders import straight
from goalnet_data.map_context import MapContextBuilder
from goalnet_data.scene.scene import Scene
from goalnet_data.shards import schema as S
from goalnet_data.shards.tensors import fixed_tensor
from goalnet_data.testing import lane_following_tracks
from goalnet_model.bev import map_bev_rasters
from goalnet_model.config import BevChannel, BevConfig

CFG = BevConfig(size_px=48, resolution_m=1.0, ahead_m=36.0)
ROW0, COL0 = 36, 24  # the actor's pixel
K, H = S.NEIGHBORS, S.HISTORY_POINTS


def hand_scene() -> Scene:
    specs = [
        LaneSpec("ahead", straight([-60.0, 0.0], [0.0, 0.0]), successors=("cross",)),
        LaneSpec("cross", straight([0.0, 0.0], [60.0, 0.0])),
        LaneSpec("oncoming", straight([60.0, 4.0], [-60.0, 4.0])),
        LaneSpec("bike", straight([-60.0, -8.0], [60.0, -8.0]), lane_type=LaneType.BIKE),
    ]
    graph = LaneGraph.from_specs(specs)
    stop = StopLine("stop", np.array([[10.0, -3.0], [10.2, -3.0], [10.2, 3.0], [10.0, 3.0]]), StopLineType.STOP_SIGN)
    light = TrafficLight("light", [0.0, -6.0], ("cross",), np.array([0]), np.array([LightState.RED.value], np.int8))
    crosswalk = np.array([[20.0, -10.0], [23.0, -10.0], [23.0, 10.0], [20.0, 10.0]])
    tracks = lane_following_tracks(graph, 1, 2, seed=0)
    return Scene("bev", "bev", tracks, graph, (stop,), (light,), crosswalks=(crosswalk,))


def rows(nb: list[tuple[float, float, float, float, float, float]], n_rows: int = 2) -> pa.Table:
    """Row 0 at the world origin with the hand scene's map; row 1 far away (no map, no neighbours)."""
    builder = MapContextBuilder(hand_scene(), MapContextConfig())
    poses = np.array([[0.0, 0.0, 0.0], [5000.0, 5000.0, 0.0]])[:n_rows]
    cols = builder.columns(poses, [10] * n_rows)
    nb_xy = np.zeros((n_rows, K, 2), np.float32)
    nb_yaw = np.zeros((n_rows, K), np.float32)
    nb_size = np.zeros((n_rows, K, 2), np.float32)
    nb_speed = np.zeros((n_rows, K), np.float32)
    nb_ok = np.zeros((n_rows, K), bool)
    past = np.zeros((n_rows, K, H - 1, 2), np.float32)
    past_ok = np.zeros((n_rows, K, H - 1), bool)
    for k, (x, y, yaw, length, width, speed) in enumerate(nb):
        nb_xy[0, k], nb_yaw[0, k], nb_size[0, k], nb_speed[0, k], nb_ok[0, k] = (
            (x, y),
            yaw,
            (length, width),
            speed,
            True,
        )
        past[0, k, :, 0] = np.arange(-(H - 1), 0) * 1.0  # 1 m per 0.5 s step, along +x of the actor frame
        past_ok[0, k] = True
    hist = np.zeros((n_rows, H, 2), np.float32)
    hist[:, :, 0] = np.arange(-(H - 1), 1) * 2.0  # 2 m per step
    cols.update(
        {
            "neighbors_xy": fixed_tensor(nb_xy, pa.float32()),
            "neighbors_yaw": fixed_tensor(nb_yaw, pa.float32()),
            "neighbors_size": fixed_tensor(nb_size, pa.float32()),
            "neighbors_speed": fixed_tensor(nb_speed, pa.float32()),
            "neighbors_valid": fixed_tensor(nb_ok, pa.bool_()),
            "neighbors_past_xy": fixed_tensor(past, pa.float32()),
            "neighbors_past_valid": fixed_tensor(past_ok, pa.bool_()),
            "history_xy": fixed_tensor(hist, pa.float32()),
            "history_valid": fixed_tensor(np.ones((n_rows, H), bool), pa.bool_()),
            "length_m": pa.array(np.full(n_rows, 4.0, np.float32)),
            "width_m": pa.array(np.full(n_rows, 2.0, np.float32)),
        }
    )
    return pa.table(cols)


def px(x: float, y: float) -> tuple[int, int]:
    return ROW0 - round(x), COL0 - round(y)


def test_map_channels() -> None:
    img = map_bev_rasters(CFG, rows([]))
    assert img.shape == (2, len(BevChannel), 48, 48) and img.dtype == np.float32
    lane = img[0, BevChannel.VEHICLE_LANE]
    assert lane[:, COL0].sum() == 48  # the lane through the actor runs the whole image height
    assert (img[0, BevChannel.LANE_COS][:, COL0] == pytest.approx(1.0)) and (
        img[0, BevChannel.LANE_SIN][:, COL0] == 0
    ).all()
    assert img[0, BevChannel.LANE_COS][:, COL0 - 4] == pytest.approx(-1.0)  # the oncoming lane, 4 m to the left
    assert img[0, BevChannel.BIKE_LANE][:, COL0 + 8].sum() == 48 and lane[:, COL0 + 8].sum() == 0
    red = img[0, BevChannel.RED_LIGHT]
    r_cross, _ = px(1.0, 0.0)
    assert red[: r_cross + 1, COL0].all() and not red[r_cross + 2 :, COL0].any()  # only the lane the light controls
    assert not img[0, BevChannel.GREEN_LIGHT].any() and not img[0, BevChannel.YELLOW_LIGHT].any()
    r_stop, c_stop = px(10.1, 0.0)
    assert img[0, BevChannel.STOP_SIGN][r_stop, c_stop - 3 : c_stop + 4].all()
    assert img[0, BevChannel.STOP_SIGN].sum() == 7 and not img[0, BevChannel.YIELD_SIGN].any()
    r_l, c_l = px(0.0, -6.0)
    assert img[0, BevChannel.LIGHT][r_l, c_l] == 1.0 and img[0, BevChannel.LIGHT].sum() == 5  # a small cross
    cw = img[0, BevChannel.CROSSWALK]
    r_cw, _ = px(21.5, 0.0)
    assert cw[r_cw, COL0 - 9 : COL0 + 10].all() and not cw[px(30.0, 0.0)[0]].any()
    # the far row has no map at all
    map_channels = [c for c in BevChannel if c < BevChannel.NEIGHBOR_BOX]
    assert not img[1, map_channels].any()


def test_actor_channels_and_history_fade() -> None:
    img = map_bev_rasters(CFG, rows([(10.0, -6.0, 0.0, 4.0, 2.0, 5.0), (12.0, -6.0, 0.0, 4.0, 2.0, 8.0)]))
    box, speed = img[0, BevChannel.NEIGHBOR_BOX], img[0, BevChannel.NEIGHBOR_SPEED]
    r, c = px(10.0, -6.0)
    assert box[r, c] == 1.0 and speed[r + 1, c] == pytest.approx(0.5)
    r2, _ = px(13.5, -6.0)
    assert speed[r2, c] == pytest.approx(0.8)
    assert speed[px(11.0, -6.0)[0], c] == pytest.approx(0.5)  # overlap: the nearer (first) neighbour wins
    nh = img[0, BevChannel.NEIGHBOR_HISTORY]
    assert nh[px(8.0, -6.0)] > 0 and nh[px(10.0, -6.0)] == pytest.approx(1.0) and nh[px(6.0, -6.0)] < nh[px(9.0, -6.0)]
    ah = img[0, BevChannel.ACTOR_HISTORY]
    values = [ah[px(-x, 0.0)] for x in (8.0, 6.0, 4.0, 2.0, 0.0)]
    assert values == pytest.approx([0.4, 0.6, 0.8, 1.0, 1.0])  # each segment at its later point's fade
    ab = img[0, BevChannel.ACTOR_BOX]
    assert ab[ROW0 - 2 : ROW0 + 3, COL0 - 1 : COL0 + 2].all() and ab.sum() <= 5 * 3 + 8
    assert not img[1, BevChannel.NEIGHBOR_BOX].any() and img[1, BevChannel.ACTOR_BOX].any()


@pytest.mark.parametrize("yaw", [0.0, 0.3, math.pi / 4, 1.2, -2.5])
def test_rotated_boxes_match_a_pixel_centre_oracle(yaw: float) -> None:
    x0, y0, length, width = 7.3, 4.6, 6.0, 2.4
    img = map_bev_rasters(CFG, rows([(x0, y0, yaw, length, width, 3.0)]))[0, BevChannel.NEIGHBOR_BOX]
    for r in range(48):
        for c in range(48):
            x, y = ROW0 - r, COL0 - c  # the pixel centre in the actor frame
            dx, dy = x - x0, y - y0
            u = math.cos(yaw) * dx + math.sin(yaw) * dy
            v = -math.sin(yaw) * dx + math.cos(yaw) * dy
            outside = max(abs(u) - length / 2, abs(v) - width / 2)
            if outside < -0.5:
                assert img[r, c] == 1.0, (r, c)  # well inside: drawn
            if outside > 0.75:
                assert img[r, c] == 0.0, (r, c)  # clearly outside: not drawn


def test_missing_map_columns_is_a_clear_error() -> None:
    t = rows([]).drop_columns(["map_lane_xy"])
    with pytest.raises(KeyError, match="map_lane_xy"):
        map_bev_rasters(CFG, t)
