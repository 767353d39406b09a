"""City layouts: the node/road graphs of the two city styles, handed to :func:`builder.build_network`.

- ``grid``: a rotated Manhattan grid; two-lane arterials with a median and right-turn-only pockets at their
  signalised crossings, one-lane local streets with roadside parking; 4-way and T intersections (some local
  links removed) under signals, all-way stops or minor-road stops; dead-end stubs at the border.
- ``organic``: a jittered triangular lattice thinned at random, so junctions have 3 to 6 roads; curvy roads
  (they leave junctions off the straight chord), roundabouts, lane drops (merges), signals at 5/6-way
  junctions.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from goalnet_data.sources.synthetic import calibration as C
from goalnet_data.sources.synthetic.builder import NodeDef, RoadDef, build_network
from goalnet_data.sources.synthetic.network import MAP_NAME_OF_STYLE, CityStyle, Control, RoadNetwork


def _connected(n: int, edges: list[tuple[int, int]]) -> bool:
    adj: dict[int, list[int]] = {i: [] for i in range(n)}
    for a, b in edges:
        adj[a].append(b)
        adj[b].append(a)
    seen = {0}
    todo = deque([0])
    while todo:
        u = todo.popleft()
        for v in adj[u]:
            if v not in seen:
                seen.add(v)
                todo.append(v)
    return len(seen) == n


def _degrees(n: int, edges: list[tuple[int, int]]) -> list[int]:
    deg = [0] * n
    for a, b in edges:
        deg[a] += 1
        deg[b] += 1
    return deg


def _add_stubs(
    pts: list[tuple[float, float]], boundary: list[int], length_m: float
) -> tuple[list[tuple[float, float]], list[tuple[int, int]]]:
    cx = float(np.mean([p[0] for p in pts]))
    cy = float(np.mean([p[1] for p in pts]))
    new_pts = list(pts)
    stubs = []
    for i in boundary:
        x, y = pts[i]
        d = math.hypot(x - cx, y - cy) or 1.0
        new_pts.append((x + length_m * (x - cx) / d, y + length_m * (y - cy) / d))
        stubs.append((i, len(new_pts) - 1))
    return new_pts, stubs


def grid_layout(seed: int, blocks_x: int = 7, blocks_y: int = 5) -> tuple[list[NodeDef], list[RoadDef]]:
    """The node/road layout of a ``grid`` city."""
    rng = np.random.default_rng([seed, 1])
    xs = np.concatenate([[0.0], np.cumsum(rng.uniform(*C.GRID_BLOCK_X_M, blocks_x - 1))])
    ys = np.concatenate([[0.0], np.cumsum(rng.uniform(*C.GRID_BLOCK_Y_M, blocks_y - 1))])
    theta = float(rng.uniform(-0.35, 0.35))
    c, s = math.cos(theta), math.sin(theta)
    origin = (700.0, 600.0)
    idx = {}
    pts: list[tuple[float, float]] = []
    for j, y in enumerate(ys):
        for i, x in enumerate(xs):
            idx[i, j] = len(pts)
            pts.append((origin[0] + c * x - s * y, origin[1] + s * x + c * y))
    art_rows = {1, blocks_y - 1} if blocks_y > 3 else {1}
    art_cols = {1, blocks_x - 2} if blocks_x > 3 else {1}
    edges: list[tuple[int, int]] = []
    arterial: dict[tuple[int, int], bool] = {}
    for j in range(blocks_y):
        for i in range(blocks_x):
            if i + 1 < blocks_x:
                e = (idx[i, j], idx[i + 1, j])
                edges.append(e)
                arterial[e] = j in art_rows
            if j + 1 < blocks_y:
                e = (idx[i, j], idx[i, j + 1])
                edges.append(e)
                arterial[e] = i in art_cols
    # drop some local links: T intersections
    for e in [e for e in edges if not arterial[e]]:
        if rng.random() < 0.18:
            trial = [x for x in edges if x != e]
            deg = _degrees(len(pts), trial)
            if _connected(len(pts), trial) and min(deg[e[0]], deg[e[1]]) >= 2:
                edges = trial
    boundary = [idx[i, j] for (i, j) in idx if i in (0, blocks_x - 1) or j in (0, blocks_y - 1)]
    n_core = len(pts)
    pts, stubs = _add_stubs(pts, sorted(boundary), 70.0)
    deg = _degrees(len(pts), edges + stubs)
    art_nodes = {n for e in edges if arterial[e] for n in e}
    nodes = []
    for n, (x, y) in enumerate(pts):
        control = Control.NONE
        if n < n_core and deg[n] >= 3:
            n_art = sum(1 for e in edges if arterial[e] and n in e)
            if n_art >= 3:
                control = Control.SIGNAL
            elif n_art == 2:
                control = Control.SIGNAL if rng.random() < C.ARTERIAL_LOCAL_SIGNAL_SHARE else Control.MINOR_STOP
            else:
                u = rng.random()
                control = (
                    Control.ALL_STOP if u < C.ALL_STOP_SHARE
                    else Control.MINOR_STOP if u < C.ALL_STOP_SHARE + C.MINOR_STOP_SHARE else Control.YIELD
                )
        nodes.append(NodeDef(x, y, False, control))
    roads = []
    for e in edges:
        a, b = e
        if arterial[e]:
            sig_a = nodes[a].control == Control.SIGNAL
            sig_b = nodes[b].control == Control.SIGNAL
            roads.append(
                RoadDef(a, b, 2, 2, median_m=1.0, pocket_at_a=sig_a and rng.random() < 0.7,
                        pocket_at_b=sig_b and rng.random() < 0.7, arterial=True,
                        midblock_crossing=rng.random() < 0.3)
            )
        else:
            roads.append(RoadDef(a, b, 1, 1, parking=rng.random() < 0.6, carpark=rng.random() < 0.2))
    for a, b in stubs:
        roads.append(RoadDef(a, b, 2 if a in art_nodes and _on_arterial_axis(a, b, pts, edges, arterial) else 1,
                             2 if a in art_nodes and _on_arterial_axis(a, b, pts, edges, arterial) else 1,
                             arterial=a in art_nodes and _on_arterial_axis(a, b, pts, edges, arterial)))
    return nodes, roads


def _on_arterial_axis(
    a: int, b: int, pts: list[tuple[float, float]], edges: list[tuple[int, int]], arterial: dict[tuple[int, int], bool]
) -> bool:
    ang = math.atan2(pts[b][1] - pts[a][1], pts[b][0] - pts[a][0])
    for e in edges:
        if arterial[e] and a in e:
            o = e[1] if e[0] == a else e[0]
            ang2 = math.atan2(pts[o][1] - pts[a][1], pts[o][0] - pts[a][0])
            if abs(abs(math.remainder(ang - ang2, 2 * math.pi)) - math.pi) < 0.3:
                return True
    return False


def _roundabouts(
    rng: np.random.Generator, pts: list[tuple[float, float]], edges: list[tuple[int, int]], deg: list[int], n_core: int
) -> set[int]:
    """The organic junctions that are roundabouts.

    Eligible: 3 to 5 roads at wide enough angles (> 0.9 rad apart); each is one with probability
    :data:`calibration.ORGANIC_ROUNDABOUT_SHARE`, and at least :data:`calibration.ORGANIC_MIN_ROUNDABOUTS` of them are
    (the lowest draws first) so that every organic city has some.
    """
    eligible: list[tuple[float, int]] = []
    for n in range(n_core):
        if not 3 <= deg[n] <= 5:
            continue
        x, y = pts[n]
        angles = sorted(
            math.atan2(pts[o][1] - y, pts[o][0] - x) for a, b in edges if n in (a, b) for o in [b if a == n else a]
        )
        gaps = [(angles[(i + 1) % len(angles)] - angles[i]) % (2 * math.pi) for i in range(len(angles))]
        if min(gaps) > 0.9:
            eligible.append((float(rng.random()), n))
    eligible.sort()
    chosen = {n for u, n in eligible if u < C.ORGANIC_ROUNDABOUT_SHARE}
    chosen.update(n for _, n in eligible[: C.ORGANIC_MIN_ROUNDABOUTS])
    return chosen


def organic_layout(seed: int, cols: int | None = None, rows: int | None = None) -> tuple[list[NodeDef], list[RoadDef]]:
    """The node/road layout of an ``organic`` city (``cols`` x ``rows`` lattice nodes, default from the calibration)."""
    cols = C.ORGANIC_LATTICE[0] if cols is None else cols
    rows = C.ORGANIC_LATTICE[1] if rows is None else rows
    rng = np.random.default_rng([seed, 2])
    spacing = C.ORGANIC_SPACING_M
    origin = (150.0, 420.0)  # the lattice, its stubs and curves stay inside the devkit canvas (1585.6 m wide)
    idx = {}
    pts: list[tuple[float, float]] = []
    for j in range(rows):
        for i in range(cols):
            x = origin[0] + i * spacing + (j % 2) * spacing / 2 + rng.uniform(-C.ORGANIC_JITTER_M, C.ORGANIC_JITTER_M)
            y = origin[1] + j * spacing * 0.866 + rng.uniform(-C.ORGANIC_JITTER_M, C.ORGANIC_JITTER_M)
            idx[i, j] = len(pts)
            pts.append((x, y))
    edges: list[tuple[int, int]] = []
    for j in range(rows):
        for i in range(cols):
            if i + 1 < cols:
                edges.append((idx[i, j], idx[i + 1, j]))
            if j + 1 < rows:
                edges.append((idx[i, j], idx[i, j + 1]))
                k = i + 1 if j % 2 == 1 else i - 1
                if 0 <= k < cols:
                    edges.append((idx[i, j], idx[k, j + 1]))
    candidates = [edges[int(k)] for k in rng.permutation(len(edges))]
    for e in candidates:
        if rng.random() > 0.3:
            continue
        trial = [x for x in edges if x != e]
        deg = _degrees(len(pts), trial)
        if _connected(len(pts), trial) and min(deg[e[0]], deg[e[1]]) >= 3:
            edges = trial
    boundary = [idx[i, j] for (i, j) in idx if i in (0, cols - 1) or j in (0, rows - 1)]
    n_core = len(pts)
    pts, stubs = _add_stubs(pts, sorted(boundary)[::2], 80.0)
    all_edges = edges + stubs
    deg = _degrees(len(pts), all_edges)
    rings = _roundabouts(rng, pts, all_edges, deg, n_core)
    nodes: list[NodeDef] = []
    for n, (x, y) in enumerate(pts):
        control = Control.NONE
        if n < n_core and deg[n] >= 3 and n not in rings:
            if deg[n] >= 5:
                control = Control.SIGNAL
            else:
                u = rng.random()
                signal = C.ORGANIC_4WAY_SIGNAL_SHARE if deg[n] == 4 else 0.0
                control = (
                    Control.SIGNAL if u < signal
                    else Control.ALL_STOP if u < signal + C.ORGANIC_ALL_STOP_SHARE
                    else Control.MINOR_STOP if u < signal + C.ORGANIC_ALL_STOP_SHARE + C.MINOR_STOP_SHARE
                    else Control.YIELD
                )
        nodes.append(NodeDef(x, y, n in rings, control))
    roads: list[RoadDef] = []
    for a, b in edges:
        two = rng.random() < 0.3
        bend_a = float(rng.uniform(-C.ORGANIC_BEND_RAD, C.ORGANIC_BEND_RAD))
        bend_b = float(rng.uniform(-C.ORGANIC_BEND_RAD, C.ORGANIC_BEND_RAD))
        length = math.hypot(pts[b][0] - pts[a][0], pts[b][1] - pts[a][1])
        if two and rng.random() < 0.5 and length > 140:
            # a lane drop half way: two lanes a -> m, one lane m -> b
            m = len(nodes)
            mx, my = (pts[a][0] + pts[b][0]) / 2, (pts[a][1] + pts[b][1]) / 2
            nodes.append(NodeDef(mx, my, False, Control.NONE))
            roads.append(RoadDef(a, m, 2, 1, bend_a_rad=bend_a))
            roads.append(RoadDef(m, b, 1, 1, bend_b_rad=bend_b))
            continue
        n_l = 2 if two else 1
        roads.append(RoadDef(a, b, n_l, n_l, bend_a_rad=bend_a, bend_b_rad=bend_b, arterial=two,
                             parking=not two and rng.random() < 0.3, carpark=rng.random() < 0.15,
                             midblock_crossing=rng.random() < 0.2))
    for a, b in stubs:
        roads.append(RoadDef(a, b, 1, 1))
    return nodes, roads


def build_city(style: CityStyle, seed: int) -> RoadNetwork:
    """Generate the road network of a city of ``style`` for ``seed``."""
    nodes, roads = grid_layout(seed) if style == CityStyle.GRID else organic_layout(seed)
    return build_network(nodes, roads, style, MAP_NAME_OF_STYLE[style], seed)
