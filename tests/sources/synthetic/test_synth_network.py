import math
from collections import Counter

import numpy as np
import pytest

from goalnet_data.geometry.arcline import principal_value
from goalnet_data.map.controls import StopLineType
from goalnet_data.sources.synthetic import calibration as C
from goalnet_data.sources.synthetic.cities import build_city
from goalnet_data.sources.synthetic.network import CANVAS_EDGE_M, CityStyle, JunctionKind, RoadNetwork, Turn


@pytest.fixture(scope="module", params=[CityStyle.GRID, CityStyle.ORGANIC])
def net(request: pytest.FixtureRequest) -> RoadNetwork:
    return build_city(request.param, 0)


def test_successors_start_where_predecessors_end(net: RoadNetwork) -> None:
    index = net.lane_index()
    n_links = 0
    for lane in net.lanes:
        x, y, yaw = lane.paths[-1].end_pose
        for s in lane.successors:
            x1, y1, yaw1 = net.lanes[index[s]].paths[0].start_pose
            assert math.hypot(x1 - x, y1 - y) < 1e-6
            assert abs(principal_value(yaw1 - yaw)) < 1e-6
            n_links += 1
        for a, b in zip(lane.paths[:-1], lane.paths[1:], strict=True):
            assert math.dist(a.end_pose[:2], b.start_pose[:2]) < 1e-6
    assert n_links > len(net.lanes) * 0.8


def test_lane_specs_carry_the_arcline_geometry(net: RoadNetwork) -> None:
    specs = net.lane_specs()
    for lane, spec in zip(net.lanes, specs, strict=True):
        poses = lane.poses(1.0)
        assert spec.centerline[0] == pytest.approx(poses[0, :2])
        assert spec.centerline[-1] == pytest.approx(poses[-1, :2])
        assert len(spec.centerline) <= len(poses)
    graph = net.lane_graph()
    assert graph.repairs.dropped_lanes == () and graph.repairs.unknown_successors == 0
    assert len(graph) == len(net.lanes)
    np.testing.assert_allclose(graph.length_m, [lane.length_m for lane in net.lanes], rtol=5e-3)  # 1 m chords


def test_connectors_link_one_lane_to_another(net: RoadNetwork) -> None:
    index = net.lane_index()
    preds = Counter(s for lane in net.lanes for s in lane.successors)
    for lane in net.lanes:
        if lane.is_connector and lane.turn != Turn.RING:
            assert len(lane.successors) == 1 and preds[lane.id] == 1
            assert lane.junction >= 0
        if lane.right_turn_only:
            assert all(net.lanes[index[s]].turn == Turn.RIGHT for s in lane.successors)


def test_connectors_do_not_loop(net: RoadNetwork) -> None:
    from goalnet_data.sources.synthetic.arcline import turning_rad

    for lane in net.lanes:
        for p in lane.paths:
            need = abs(principal_value(p.end_pose[2] - p.start_pose[2]))
            assert turning_rad(p) <= need + 1.2, (lane.id, p)


def test_map_lies_inside_the_devkit_canvas(net: RoadNetwork) -> None:
    w, h = CANVAS_EDGE_M[net.map_name]
    pts = np.concatenate([lane.poses(2.0)[:, :2] for lane in net.lanes])
    assert pts.min() > 0 and pts[:, 0].max() < w and pts[:, 1].max() < h


def test_grid_city_features() -> None:
    net = build_city(CityStyle.GRID, 0)
    kinds = Counter(j.kind for j in net.junctions)
    assert kinds[JunctionKind.FOUR_WAY] > 0 and kinds[JunctionKind.T] > 0
    assert any(lane.right_turn_only for lane in net.lanes)
    types = {s.type for s in net.stop_lines}
    assert {StopLineType.STOP_SIGN, StopLineType.TRAFFIC_LIGHT, StopLineType.TURN_STOP} <= types
    assert net.lights and len(net.parking_spots) > 0
    assert max(sum(1 for x in net.lanes if x.road == r and not x.is_connector) for r in range(len(net.roads))) >= 4


def test_organic_city_features() -> None:
    net = build_city(CityStyle.ORGANIC, 0)
    kinds = Counter(j.kind for j in net.junctions)
    for k in (JunctionKind.FIVE_WAY, JunctionKind.SIX_WAY, JunctionKind.ROUNDABOUT, JunctionKind.MERGE):
        assert kinds[k] > 0, k
    assert StopLineType.YIELD in {s.type for s in net.stop_lines}
    curvy = [lane for lane in net.lanes if not lane.is_connector and any(p.radius < 900 for p in lane.paths)]
    assert len(curvy) > len(net.lanes) // 10


def test_same_seed_same_map_different_seed_different_map() -> None:
    a, b, c = build_city(CityStyle.ORGANIC, 4), build_city(CityStyle.ORGANIC, 4), build_city(CityStyle.ORGANIC, 5)
    assert [lane.paths for lane in a.lanes] == [lane.paths for lane in b.lanes]
    assert [lane.paths for lane in a.lanes] != [lane.paths for lane in c.lanes]


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_every_organic_city_keeps_roundabouts_and_big_junctions(seed: int) -> None:
    """City 2 stays rich for any seed: the calibrated minimum of roundabouts, and 5/6-way junctions."""
    kinds = Counter(j.kind for j in build_city(CityStyle.ORGANIC, seed).junctions)
    assert kinds[JunctionKind.ROUNDABOUT] >= C.ORGANIC_MIN_ROUNDABOUTS
    assert kinds[JunctionKind.FIVE_WAY] + kinds[JunctionKind.SIX_WAY] >= 3
