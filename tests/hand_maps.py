"""Hand-built lane maps for tests: straight road, N-way intersections, right-turn-only lane, roundabout,
lane that ends, fan-out tree, a lane that is its own successor, a crossover ladder. Each returns LaneSpecs with
readable ids."""

from __future__ import annotations

import math

import numpy as np

from goalnet_data.map import LaneSpec
from goalnet_data.map.builders import arc, connector, straight

LANE_W = 3.5


def straight_road(length_m: float = 200.0) -> list[LaneSpec]:
    return [LaneSpec("a", straight([0.0, 0.0], [length_m, 0.0]))]


def lane_that_ends(length_m: float = 30.0) -> list[LaneSpec]:
    return [LaneSpec("dead_end", straight([0.0, 0.0], [length_m, 0.0]))]


def star_intersection(n_arms: int, arm_m: float = 100.0, box_m: float = 10.0) -> list[LaneSpec]:
    """n arms at angles 2 pi k / n; each has an incoming lane ``in_k`` and an outgoing lane ``out_k``
    (driving on the right); connectors ``c_k_j`` join every incoming lane to every other arm's outgoing lane."""
    specs: dict[str, LaneSpec] = {}
    succ: dict[str, list[str]] = {}
    geoms: dict[str, np.ndarray] = {}
    poses = {}
    for k in range(n_arms):
        th = 2 * math.pi * k / n_arms
        u = np.array([math.cos(th), math.sin(th)])  # outward
        left_out = np.array([-u[1], u[0]])
        # outgoing drives outward on the right: right of outward = -left_out
        out_off = -left_out * LANE_W / 2
        in_off = left_out * LANE_W / 2  # incoming drives inward; its right side is +left_out
        geoms[f"out_{k}"] = straight(u * box_m + out_off, u * arm_m + out_off)
        geoms[f"in_{k}"] = straight(u * arm_m + in_off, u * box_m + in_off)
        poses[k] = (u * box_m + in_off, th + math.pi, u * box_m + out_off, th)
    for k in range(n_arms):
        succ[f"in_{k}"] = []
        for j in range(n_arms):
            if j == k:
                continue
            cid = f"c_{k}_{j}"
            end_in, yaw_in, _, _ = poses[k]
            _, _, start_out, yaw_out = poses[j]
            geoms[cid] = connector(end_in, yaw_in, start_out, yaw_out)
            succ[cid] = [f"out_{j}"]
            succ[f"in_{k}"].append(cid)
    for lid, g in geoms.items():
        specs[lid] = LaneSpec(lid, g, tuple(succ.get(lid, ())), is_intersection=lid.startswith("c_"))
    return list(specs.values())


def right_turn_only_approach() -> list[LaneSpec]:
    """A 4-way where the approach from the west has two lanes: ``in_inner`` (straight, left) and
    ``in_right_only`` (right turn only), 3.5 m apart."""
    lanes = [s for s in star_intersection(4) if not s.id.startswith(("in_2", "c_2_"))]
    # arm 2 points west (angle pi): incoming lanes drive east, at y = -1.75 (inner) and y = -5.25 (outer)
    inner = straight([-100.0, -1.75], [-10.0, -1.75])
    outer = straight([-100.0, -5.25], [-10.0, -5.25])
    out = {s.id: s for s in lanes}
    end_out = {k: out[f"out_{k}"].centerline[0] for k in (0, 1, 3)}
    yaw_out = {0: 0.0, 1: math.pi / 2, 3: -math.pi / 2}
    new = [
        LaneSpec("in_inner", inner, ("c_inner_0", "c_inner_1")),
        LaneSpec("in_right_only", outer, ("c_right_3",)),
        LaneSpec("c_inner_0", connector(inner[-1], 0.0, end_out[0], yaw_out[0]), ("out_0",), True),
        LaneSpec("c_inner_1", connector(inner[-1], 0.0, end_out[1], yaw_out[1]), ("out_1",), True),
        LaneSpec("c_right_3", connector(outer[-1], 0.0, end_out[3], yaw_out[3]), ("out_3",), True),
    ]
    return lanes + new


def roundabout(radius_m: float = 8.0) -> list[LaneSpec]:
    """A counter-clockwise ring of four quarter arcs ``ring_k`` (circumference < 80 m, so paths loop),
    with an entry from the south-west and exits ``exit_k`` leaving radially at each quarter's end."""
    specs: list[LaneSpec] = []
    for k in range(4):
        a0, a1 = k * math.pi / 2, (k + 1) * math.pi / 2
        ring = arc([0.0, 0.0], radius_m, a0, a1, spacing_m=0.5)
        specs.append(LaneSpec(f"ring_{k}", ring, (f"ring_{(k + 1) % 4}", f"exit_{k}"), True))
        u = np.array([math.cos(a1), math.sin(a1)])
        specs.append(LaneSpec(f"exit_{k}", straight(u * radius_m, u * (radius_m + 100.0)), ()))
    start = np.array([radius_m, 0.0])
    specs.append(LaneSpec("entry", straight(start + [0.0, -60.0], start + [0.0, -0.01]), ("ring_0",)))
    return specs


def fan_out_tree(depth: int, lane_m: float = 10.0) -> list[LaneSpec]:
    """A binary tree of ``lane_m`` lanes, ``depth`` levels: 2**(depth - 1) leaves."""
    specs: list[LaneSpec] = []

    def add(name: str, start: np.ndarray, heading: float, level: int) -> None:
        end = start + lane_m * np.array([math.cos(heading), math.sin(heading)])
        children = (f"{name}L", f"{name}R") if level + 1 < depth else ()
        specs.append(LaneSpec(name, straight(start, end), children))
        if children:
            add(children[0], end, heading + 0.05, level + 1)
            add(children[1], end, heading - 0.05, level + 1)

    add("t", np.array([0.0, 0.0]), 0.0, 0)
    return specs


def circular_lane(radius_m: float = 5.0, spacing_m: float = 0.5) -> list[LaneSpec]:
    """One counter-clockwise circle ``loop`` centred on the origin, starting and ending at (radius, 0), whose
    successor is itself: the lane and its own continuation form a closed circle."""
    n = max(8, math.ceil(2 * math.pi * radius_m / spacing_m))
    th = 2 * math.pi * np.arange(n + 1) / n
    ring = radius_m * np.stack([np.cos(th), np.sin(th)], axis=1)
    return [LaneSpec("loop", ring, ("loop",))]


def crossover_ladder(sections: int, section_m: float = 10.0) -> list[LaneSpec]:
    """Two parallel lanes 3.5 m apart (``a_i`` at y = 0, ``b_i`` at y = 3.5, section i spanning
    x in [i, i + 1] * section_m) with crossovers ``ab_i`` / ``ba_i`` over every section: from the end of any
    section one may go straight or cross, so k sections give 2^k lane sequences."""
    specs: list[LaneSpec] = []
    for i in range(sections):
        x0, x1 = i * section_m, (i + 1) * section_m
        nxt_a = (f"a_{i + 1}", f"ab_{i + 1}") if i + 1 < sections else ()
        nxt_b = (f"b_{i + 1}", f"ba_{i + 1}") if i + 1 < sections else ()
        specs.append(LaneSpec(f"a_{i}", straight([x0, 0.0], [x1, 0.0]), nxt_a))
        specs.append(LaneSpec(f"b_{i}", straight([x0, LANE_W], [x1, LANE_W]), nxt_b))
        specs.append(LaneSpec(f"ab_{i}", straight([x0, 0.0], [x1, LANE_W]), nxt_b, True))
        specs.append(LaneSpec(f"ba_{i}", straight([x0, LANE_W], [x1, 0.0]), nxt_a, True))
    return specs
