import numpy as np
import pytest

from goalnet_data.map.controls import LightState, StopLineType
from goalnet_data.sources.synthetic import calibration
from goalnet_data.sources.synthetic.cities import build_city
from goalnet_data.sources.synthetic.network import CityStyle
from goalnet_data.sources.synthetic.routes import build_route, crossing_gates
from goalnet_data.sources.synthetic.simmap import SimMap, build_sim_map
from goalnet_data.sources.synthetic.traffic import Drivers, TrafficResult, priority_ranks, simulate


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
    # speed factor 1: nobody exceeds the highest free-flow speed (arterials)
    assert np.median(v) > 1.0 and v.max() < calibration.ARTERIAL_SPEED_MPS + 0.1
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


def test_vehicles_wait_in_front_of_a_busy_ped_crossing() -> None:
    net = build_city(CityStyle.GRID, 2)
    sm = build_sim_map(net)
    rng = np.random.default_rng(1)
    lanes = np.flatnonzero(~sm.is_item & (sm.length_m > 20))
    routes = [build_route(sm, rng, int(lane), 0.0, 500.0) for lane in rng.choice(lanes, 120, replace=False)]
    all_gates = crossing_gates(net, routes, list(range(len(net.crossings))))
    # the crossing most routes run over, occupied for the whole run
    counts = np.bincount([g[2] for gs in all_gates for g in gs], minlength=len(net.crossings))
    c = int(np.argmax(counts))
    gates = [[g for g in gs if g[2] == c] for gs in all_gates]
    n = len(routes)
    drivers = Drivers(
        length_m=np.full(n, 4.6), speed_factor=np.ones(n), accel_mps2=np.full(n, 1.8), decel_mps2=np.full(n, 2.5),
        headway_s=np.full(n, 1.3), min_gap_m=np.full(n, 2.0), max_speed_mps=np.full(n, 30.0),
    )
    busy = np.ones((len(net.crossings), 161), dtype=bool)
    res = simulate(sm, routes, np.zeros(n), np.zeros(n), drivers, 0.0, 40.0, 0.25, gates, busy)
    free = simulate(sm, routes, np.zeros(n), np.zeros(n), drivers, 0.0, 40.0, 0.25, gates, busy & False)
    waited = crossed_free = 0
    for i, gs in enumerate(gates):
        if not gs or gs[0][0] < 40.0:  # only vehicles starting well before the crossing
            continue
        front = res.s_m[i] + 2.3
        assert front.max() <= gs[0][0] + 0.5, f"vehicle {i} drove onto a busy crossing"
        waited += 1
        crossed_free += int((free.s_m[i] + 2.3).max() > gs[0][1])
    assert waited >= 2 and crossed_free >= 1


def test_lower_priority_vehicles_wait_for_a_gap(run) -> None:
    """Stop / yield / left-turn vehicles rarely enter a junction item just in front of a fast priority vehicle.

    Gap acceptance (``calibration.GAP_MARGIN_S``): when one enters, a vehicle of a higher right-of-way rank faster
    than 5 m/s and less than 1.5 s from a conflicting item is rare (before, minor vehicles went whenever no
    conflicting reservation was held: 1 of 53 entries in the grid fixture, 2 of 53 in the organic one; now 1 of 62
    and 1 of 51, let through by the deadlock patience). A weak check: most of the braking it removed happened
    farther out than 1.5 s, see ``scripts/sim_brake_check.py``.
    """
    sm, routes, drivers, res = run
    rank = priority_ranks(sm)
    fronts = res.s_m + drivers.length_m[:, None] / 2
    entries = [dict(zip(r.lanes, r.entry_s, strict=True)) for r in routes]
    checked = cut_in = 0
    for i, lane, k in _crossings(sm, routes, drivers, res):
        higher = [c for c in sm.conflicts[lane] if rank[c] > rank[lane]]
        if not higher or k < 4:
            continue
        checked += 1
        cut_in += any(
            j != i and res.active[j, k] and c in ent and fronts[j, k] < ent[c] and res.v_mps[j, k] > 5.0
            and (ent[c] - fronts[j, k]) / res.v_mps[j, k] < 1.5
            for j, ent in enumerate(entries) for c in higher
        )
    assert checked > 20
    assert cut_in <= 0.025 * checked, f"{cut_in} of {checked} minor entries cut in front of a priority vehicle"
