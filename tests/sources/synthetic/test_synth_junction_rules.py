"""Junction rules of the calibrated traffic: main-road green split, right of way ranks, conflict zones."""

from __future__ import annotations

import numpy as np
import pytest

from goalnet_data.map.controls import LightState, StopLineType
from goalnet_data.sources.synthetic.cities import build_city
from goalnet_data.sources.synthetic.network import CityStyle, Control, JunctionKind, Turn
from goalnet_data.sources.synthetic.simmap import SimMap, build_sim_map
from goalnet_data.sources.synthetic.traffic import priority_ranks


@pytest.fixture(scope="module")
def grid() -> SimMap:
    """Seed 1: its grid has an arterial x local signal (the main-road green split) besides arterial x arterial ones."""
    return build_sim_map(build_city(CityStyle.GRID, 1))


def test_main_road_phase_is_green_longer(grid: SimMap) -> None:
    net = grid.network
    split = [j for j, c in enumerate(net.light_cycles) if len(c) >= 7]
    assert split, "no junction with a main-road green split"
    for j in split:
        _offset, green, yellow, all_red, n_phase, main, main_green = net.light_cycles[j]
        assert main_green > green
        lights = [k for k, rec in enumerate(net.lights) if rec.junction == j]
        period = main_green + green * (n_phase - 1) + n_phase * (yellow + all_red)
        times = np.arange(0.0, period, 0.25) + 1000.0
        states = {k: grid.light_states(k, times) for k in lights}
        greens = np.stack([states[k] == LightState.GREEN.value for k in lights])
        phase_of = {k: net.lights[k].phase for k in lights}
        for k in lights:
            on = greens[lights.index(k)].sum() * 0.25
            want = main_green if phase_of[k] == int(main) else green
            assert on == pytest.approx(want, abs=0.5)
            # lights of different phases are never green together
            for k2 in lights:
                if phase_of[k2] != phase_of[k]:
                    assert not (greens[lights.index(k)] & greens[lights.index(k2)]).any()


def test_old_five_field_cycles_keep_their_meaning(grid: SimMap) -> None:
    net = grid.network
    plain = [j for j, c in enumerate(net.light_cycles) if len(c) == 5]
    for j in plain[:3]:
        offset, green, yellow, all_red, n_phase = net.light_cycles[j]
        slot = green + yellow + all_red
        for k in [k for k, rec in enumerate(net.lights) if rec.junction == j]:
            rec = net.lights[k]
            t = rec.phase * slot + green / 2 - offset + 10 * slot * n_phase
            assert grid.light_state(k, t) == LightState.GREEN
            assert grid.light_state(k, t + green / 2 + yellow / 2) == LightState.YELLOW
            assert grid.light_state(k, t + slot) == LightState.RED


def test_priority_ranks(grid: SimMap) -> None:
    rank = priority_ranks(grid)
    for k, lane in enumerate(grid.network.lanes):
        if grid.control[k] in (StopLineType.STOP_SIGN, StopLineType.YIELD):
            assert rank[k] == 0
        elif lane.turn == Turn.LEFT:  # under a signal or from an uncontrolled road: yields to oncoming traffic
            assert rank[k] == 1
        else:
            assert rank[k] == 2
    assert {0, 1, 2} <= set(rank[grid.is_item].tolist())


def test_conflict_zones_lie_on_the_items(grid: SimMap) -> None:
    pairs = [(a, b) for a in range(len(grid.conflicts)) for b in grid.conflicts[a]]
    assert pairs
    for a, b in pairs:
        exit_m = grid.conflict_exit_m[a, b]
        assert 0.0 <= exit_m <= grid.length_m[a] + 1e-9
        # past the zone the two centrelines are apart
        beyond = grid.cum_m[a] > exit_m + 0.5
        if beyond.any():
            pa, pb = grid.centerlines[a][beyond], grid.centerlines[b]
            d = np.hypot(pa[:, None, 0] - pb[None, :, 0], pa[:, None, 1] - pb[None, :, 1])
            assert d.min() >= 2.2 - 1e-6


@pytest.mark.parametrize("style", [CityStyle.GRID, CityStyle.ORGANIC])
def test_yield_junctions_have_a_priority_road(style: CityStyle) -> None:
    """At a yield-controlled intersection only the minor road yields: the priority road's movements have no control.

    (Before, every approach of a yield junction yielded, first come first served, and vehicles on every road braked
    for each other's reservations.) Merges and roundabouts keep their yield lines on every entry.
    """
    net = build_city(style, 0)
    sm = build_sim_map(net)
    seen = 0
    for ji, j in enumerate(net.junctions):
        if j.control != Control.YIELD or j.kind in (JunctionKind.MERGE, JunctionKind.ROUNDABOUT):
            continue
        controls = {sm.control[k] for k, lane in enumerate(net.lanes) if sm.is_item[k] and lane.junction == ji}
        assert controls == {None, StopLineType.YIELD}, (ji, controls)
        seen += 1
    assert seen >= 3
