import numpy as np
import pytest

from goalnet_data.map.controls import LightState, StopLineType
from goalnet_data.sources.synthetic.cities import build_city
from goalnet_data.sources.synthetic.network import CityStyle
from goalnet_data.sources.synthetic.routes import build_route
from goalnet_data.sources.synthetic.simmap import SimMap, build_sim_map
from goalnet_data.sources.synthetic.traffic import Drivers, TrafficResult, simulate


@pytest.fixture(scope="module", params=[CityStyle.GRID, CityStyle.ORGANIC])
def run(request: pytest.FixtureRequest) -> tuple[SimMap, list, Drivers, TrafficResult]:
    sm = build_sim_map(build_city(request.param, 2))
    rng = np.random.default_rng(0)
    lanes = np.flatnonzero(~sm.is_item & (sm.length_m > 20))
    starts = rng.choice(lanes, size=70, replace=False)
    routes = [build_route(sm, rng, int(lane), 0.0, 600.0) for lane in starts]
    n = len(routes)
    drivers = Drivers(
        length_m=np.full(n, 4.6), speed_factor=np.ones(n), accel_mps2=np.full(n, 1.8), decel_mps2=np.full(n, 2.5),
        headway_s=np.full(n, 1.3), min_gap_m=np.full(n, 2.0), max_speed_mps=np.full(n, 30.0),
    )
    res = simulate(sm, routes, np.zeros(n), np.zeros(n), drivers, 100.0, 60.0)
    return sm, routes, drivers, res


def _crossings(sm: SimMap, routes: list, drivers: Drivers, res: TrafficResult):
    for i, r in enumerate(routes):
        front = res.s_m[i] + drivers.length_m[i] / 2
        for lane, e in zip(r.lanes, r.entry_s, strict=True):
            if not sm.is_item[lane] or front[0] >= e:
                continue
            k = np.flatnonzero(front >= e)
            if len(k):
                yield i, lane, int(k[0])


def test_vehicles_move_and_stop(run) -> None:
    _, _, _, res = run
    v = res.v_mps[:, 20:][res.active[:, 20:]]
    assert np.median(v) > 1.0 and v.max() < 16.0
    assert (v < 0.3).mean() > 0.05  # queues at stop lines and lights
    assert np.all(np.diff(res.s_m, axis=1) >= -1e-9)


def test_no_vehicle_enters_on_a_long_red(run) -> None:
    sm, routes, drivers, res = run
    checked = 0
    for _, lane, k in _crossings(sm, routes, drivers, res):
        if sm.light[lane] < 0:
            continue
        checked += 1
        t = 100.0 + res.times_s[k]
        red_for = 0.0
        while sm.light_state(int(sm.light[lane]), t - red_for) == LightState.RED and red_for < 10:
            red_for += 0.25
        assert red_for <= 3.0, f"entered {lane} after {red_for} s of red"
    assert checked > 5


def test_vehicles_halt_at_stop_signs(run) -> None:
    sm, routes, drivers, res = run
    checked = 0
    for i, lane, k in _crossings(sm, routes, drivers, res):
        if sm.control[lane] != StopLineType.STOP_SIGN or k < 40:
            continue
        checked += 1
        assert res.v_mps[i, max(k - 60, 0) : k + 1].min() < 0.45
    assert checked > 3


def test_followers_keep_their_distance(run) -> None:
    _, routes, _, res = run
    close = 0
    total = 0
    for k in range(0, res.s_m.shape[1], 8):
        pts = []
        for i, r in enumerate(routes):
            if res.active[i, k]:
                pts.append(r.xy[min(int(res.s_m[i, k] / 0.5), len(r.xy) - 1)])
        p = np.asarray(pts)
        d = np.hypot(p[:, None, 0] - p[None, :, 0], p[:, None, 1] - p[None, :, 1])
        iu = np.triu_indices(len(p), 1)
        close += int((d[iu] < 2.0).sum())
        total += len(p)
    assert close <= 0.01 * total
