"""The traffic calibration: every behavioural constant of the simulator in one place, with its target.

The defaults make the default synthetic worlds move like the real nuScenes-mini copy
(``../shared/realdata/nuscenes-mini``, 10 real scenes of Boston Seaport and Singapore, built with
``goalnet-data build --source nuscenes``), measured on the evaluation rows of App. B.1 (not parked, full 6 s
future, moved >= 1 m) with ``goalnet-data compare`` (:mod:`goalnet_data.realism`). The real targets and the
bands the default worlds must stay inside (issue #15; checked by ``tests/sources/synthetic/test_synth_realism.py``
and reported in ``results/realism/``):

| statistic (eval rows) | real nuScenes-mini (1,139 rows) | band |
|---|---:|---|
| speed median / p90 | 5.86 / 13.38 m/s | +-20 % |
| share below 0.5 m/s | 17.8 % | +-5 points |
| 6 s displacement median / p90 | 39.4 / 85.8 m | +-20 % |
| turning share (App. D.1: end heading > 10 deg) | 29.5 % | +-5 points |
| goals per actor (mean) | 2.38 (per-scene means 1.59 .. 4.37 over the 8 scenes with >= 50 rows) | inside 1.59 .. 4.37 |

Measured with ``bash scripts/realism_report.sh`` (24 scenes, seed 0; ``results/realism/``), both cities are
inside every band:

| statistic (eval rows) | grid (City 1) | organic (City 2) |
|---|---:|---:|
| speed median / p90 | 6.05 / 15.1 m/s | 6.52 / 13.5 m/s |
| share below 0.5 m/s | 21.3 % | 18.5 % |
| 6 s displacement median / p90 | 39.5 / 85.7 m | 35.3 / 76.3 m |
| turning share | 29.2 % | 29.3 % |
| goals per actor | 2.00 | 3.40 |

Braking over the 6 s future (``scripts/sim_brake_check.py --shards``: moving rows >= 5 m/s, mean along-track offset
of the 6 s position from constant velocity; real nuScenes-mini -2.6 m, its straight rows -0.8 m, 20 % of its moving
rows turn): grid -8.8 m (straight rows -3.3 m, 35 % turn), organic -15.4 m (straight -10.4 m, 45 % turn); before
the gap-acceptance rules below (main at b1cc793) the grid was at -12.0 m (straight -7.4 m), and 28 % of its moving
rows slowed below 2 m/s within the 6 s (now 19 %; real 7 %). Still far from real:
the rest is mostly turning (synthetic moving vehicles turn within 6 s twice as often as real ones, and fast ones
do: 20 % of grid rows >= 12 m/s against 3 % real) and, in the organic city, red-light queues at its
three-phase signals.

(main at 8cef9c2, before any calibration: grid 1.18 / 6.66 m/s, 42 %, 8.0 / 36.5 m, 21.9 %; main at 51d5771: the
organic city turned 46 % and covered 27.9 / 61.9 m.) Other seeds scatter: organic seed 1 turns 38-40 % and covers
~28-30 m (outside), so the organic bands hold for seed 0 with little margin (turning and displacement median).
The organic city keeps its richness: 5/6-way junctions (always signalised), at least
:data:`ORGANIC_MIN_ROUNDABOUTS` roundabouts, lane drops, and about 1.6x the grid's goals per actor.

What each group of constants controls and why it has its value:

- free-flow speeds by road class: arterials 17 m/s (61 km/h), local streets 13.5 m/s, times the driver's factor;
  the real p90 of 13.4 m/s needs arterials above the 50 km/h limit (drivers exceed it); curve speeds from
  :data:`LATERAL_ACCEL_MPS2`, braking for them planned at :data:`CURVE_DECEL_MPS2`;
- demand: the gap between vehicles placed on a lane (:data:`SPAWN_GAP_M` + an exponential of mean
  :data:`SPAWN_MEAN_EXTRA_M`, organic :data:`ORGANIC_SPAWN_MEAN_EXTRA_M`), below saturation so that most vehicles
  drive at their desired speed; vehicles start near it (:data:`START_SPEED_SHARE` of the driver's desired speed);
  vehicles are placed within ``WorldConfig.spawn_radius_m`` (220 m) of the ego's route so that traffic keeps
  flowing into the annotated area, and annotated within
  ``WorldConfig.annotation_radius_m`` (80-110 m) so that moving vehicles have their 6 s of future;
- signal timing: green per phase (:data:`GREEN_TWO_PHASE_S`, :data:`GREEN_MULTI_PHASE_S`), a longer green for the
  main road's phase where it crosses minor roads (:data:`MAIN_GREEN_S`), yellow, all-red; signals on only
  :data:`ARTERIAL_LOCAL_SIGNAL_SHARE` of the arterial x local junctions;
- IDM: time headway, comfortable deceleration, jam distance, car acceleration ranges;
- junctions: right of way (stop / yield < left turn < main road, ``traffic.priority_ranks``; a left turn from an
  uncontrolled road yields to oncoming traffic too), gap acceptance (a lower-priority vehicle goes only if it clears
  the conflict zone :data:`GAP_MARGIN_S` before a priority vehicle gets there), yield junctions with a priority
  road (only the minor road yields; before every approach did, first come first served), a vehicle blocks a
  conflicting connector only until it has passed their shared zone (:data:`CLEAR_MARGIN_M`), patience
  :data:`DEADLOCK_S`; reservations asked for within a braking-dependent distance (:data:`REQUEST_DECEL_X2_MPS2`);
- stop signs: a full stop (below :data:`STOP_SIGN_SPEED_MPS` close to the line) for :data:`STOP_SIGN_DWELL_S`, then
  go when the junction is free; :data:`ALL_STOP_SHARE` all-way stops and :data:`MINOR_STOP_SHARE` minor-road stops
  among the grid's local junctions (was 0.45: most local-street vehicles stopped at every junction);
- red lights and stop signs are seen from :data:`CONTROL_SEEN_M` (drivers brake for them smoothly instead of
  meeting a closed gate a few metres before the line, which made hard braking and stop-and-go micro-stops);
- geometry: block lengths (:data:`GRID_BLOCK_X_M`), organic lattice spacing and curviness: how often traffic meets
  a junction;
- the organic city (City 2) has its own constants: its App. D.1 turning share was 46 % because a quarter of its
  6 s futures crossed one of 11 roundabouts and its 215 m links put a junction into most futures; now a 5 x 7
  lattice at 265 m (:data:`ORGANIC_LATTICE`, :data:`ORGANIC_SPACING_M`), roundabouts only at
  :data:`ORGANIC_MIN_ROUNDABOUTS` junctions (:data:`ORGANIC_ROUNDABOUT_SHARE` beyond that), signals at 5/6-way
  and :data:`ORGANIC_4WAY_SIGNAL_SHARE` of the 4-way junctions, few all-way stops (:data:`ORGANIC_ALL_STOP_SHARE`;
  every all-way stop slowed every vehicle: the displacement gap), and a faster one-lane road class
  (:data:`ORGANIC_LOCAL_SPEED_MPS`);
- route choice: the weight of going straight on at a junction (:data:`STRAIGHT_WEIGHT`, organic
  :data:`ORGANIC_STRAIGHT_WEIGHT`: the turning share).

Still off (``results/realism/README.md``): stop durations (most synthetic stop runs are the first row of a track,
whose speed is unknown; real tracks more often start in a long wait), lane changes (grid 1.6 %, organic 1.1 %
against 6.4 %), longitudinal acceleration (synthetic eval rows brake more: median -0.05 / -0.38 m/s^2 against 0.0;
before the gap-acceptance rules -0.16 / -0.43), braking over the 6 s future (above).
"""

from __future__ import annotations

REAL_TARGETS: dict[str, float] = {
    "speed median": 5.858,
    "speed p90": 13.380,
    "share below 0.5 m/s": 0.1782,
    "6 s displacement median": 39.37,
    "6 s displacement p90": 85.79,
    "turning share": 0.2950,
}
"""The real nuScenes-mini statistics of the table above, keyed like :data:`goalnet_data.realism.bands.BANDS`."""
REAL_GOALS_RANGE = (1.591, 4.373)
"""Min and max per-scene mean goals per actor of real nuScenes-mini (scenes with >= 50 evaluation rows)."""

LATERAL_ACCEL_MPS2 = 3.3
"""Lateral acceleration drivers accept in curves and turns: the curve speed is sqrt(a / curvature)."""
ARTERIAL_SPEED_MPS = 17.0
"""Free-flow speed on arterials (61 km/h) and on connectors/ring lanes before the curve limit."""
LOCAL_SPEED_MPS = 13.5
"""Free-flow speed on local streets (49 km/h)."""
ORGANIC_LOCAL_SPEED_MPS = 15.0
"""Free-flow speed on the organic city's one-lane roads."""
CURVE_DECEL_MPS2 = 2.0
"""Deceleration drivers plan with when they slow down for a curve ahead (how early they brake; was 2.8, late and
hard braking before turns; ``traffic.LOOKAHEAD_POINTS`` covers the 85 m this needs from arterial speed)."""
CAR_SPEED_FACTOR = (0.92, 1.08)
"""Car drivers' speed preference, a factor on the allowed speed (uniform range)."""
CAR_ACCEL_MPS2 = (1.8, 2.8)
"""IDM maximum acceleration a of cars (the other vehicle classes keep theirs, in ``agents.VEHICLE_CLASSES``)."""

SPAWN_GAP_M = 25.0
"""Smallest gap between two vehicles placed on a lane."""
SPAWN_MEAN_EXTRA_M = 110.0
"""Mean of the exponential extra gap (divided by the scene's traffic density)."""
ORGANIC_SPAWN_MEAN_EXTRA_M = 140.0
"""The same in the organic city: its one-lane roads meet three-phase signals (red two thirds of the time), so the
grid's demand queued there (most moving vehicles ended 6 s later behind a red-light queue)."""
START_SPEED_SHARE = (0.85, 1.0)
"""Initial speed as a share of the driver's desired speed at the start (uniform range; before: of the allowed speed
capped at 10 m/s, so most vehicles were still accelerating at the first keyframes)."""

GREEN_TWO_PHASE_S = (9.0, 15.0)
"""Green time per phase at two-phase signals."""
GREEN_MULTI_PHASE_S = (12.0, 18.0)
"""Green time per phase at signals with three or more phases (5/6-way junctions)."""
MAIN_GREEN_S = (25.0, 40.0)
"""Green time of the main road's phase where a main road crosses minor ones."""
YELLOW_S = 3.0
ALL_RED_S = 1.5

HEADWAY_S = (0.9, 1.6)
"""IDM time headway T."""
DECEL_MPS2 = (2.0, 3.2)
"""IDM comfortable deceleration b."""
MIN_GAP_M = (1.5, 3.0)
"""IDM jam distance s0."""

STOP_SIGN_SPEED_MPS = 0.4
"""A vehicle this slow within 4 m of a stop line has stopped there (a full stop)."""
STOP_SIGN_DWELL_S = 0.5
"""... for this long before it may go."""
GRID_BLOCK_X_M = (180.0, 250.0)
"""Grid block lengths along x (uniform): junction spacing, so how often traffic meets a control."""
GRID_BLOCK_Y_M = (150.0, 220.0)
ORGANIC_SPACING_M = 265.0
"""Organic lattice spacing between junctions."""
ORGANIC_LATTICE = (5, 7)
"""Organic lattice nodes (columns, rows); with the spacing it must fit the devkit's one-north canvas (1585.6 m wide)."""
ORGANIC_BEND_RAD = 0.09
"""Organic roads leave and reach their junctions up to this far off the straight chord (curvy roads)."""
ORGANIC_ROUNDABOUT_SHARE = 0.0
"""Probability that an organic junction of 3 to 5 roads with wide enough angles is a roundabout."""
ORGANIC_MIN_ROUNDABOUTS = 4
"""... and at least this many roundabouts per organic city (where that many junctions can be one)."""
ORGANIC_4WAY_SIGNAL_SHARE = 0.2
"""Share of organic 4-way junctions with signals (5/6-way ones always have them)."""
ORGANIC_ALL_STOP_SHARE = 0.1
"""Share of the other organic junctions (3/4-way) with all-way stops (then minor-road stops, then yield)."""
ORGANIC_JITTER_M = 18.0
"""Organic lattice nodes are moved up to this far (uniform, each axis) off the regular lattice."""
ARTERIAL_LOCAL_SIGNAL_SHARE = 0.15
"""Share of grid arterial x local junctions with signals (the others: the local street stops)."""
ALL_STOP_SHARE = 0.1
"""Share of grid local-street junctions with all-way stops (then minor-road stops, then yield)."""
MINOR_STOP_SHARE = 0.15

STRAIGHT_WEIGHT = 1.7
"""Route-choice weight of going straight on at a junction (left 1.0, right 1.2, ring 1.0)."""

ORGANIC_STRAIGHT_WEIGHT = 1.6
"""The same weight in the organic city."""

REQUEST_DECEL_X2_MPS2 = 8.0
"""A vehicle asks for a junction item within v^2 / this + :data:`REQUEST_MIN_M` of it (twice the braking used)."""
REQUEST_MIN_M = 4.0
CONTROL_SEEN_M = 70.0
"""Red lights and stop signs closer than this are an obstacle at the stop line (drivers brake early and smoothly)."""
REQUEST_FLOOR_M = 8.0
"""... and never farther out than needed: at least this distance."""
DEADLOCK_S = 1.5
"""Vehicles refused for longer than this by conflicts alone are let through (patience at yields)."""
COMMIT_DECEL_MPS2 = 4.0
"""A vehicle that cannot stop before a junction item at this deceleration keeps its reservation (right of way)."""
GAP_MARGIN_S = 2.0
"""Gap acceptance: a vehicle takes a junction item only if it can clear each conflict zone (from its speed, at its
IDM acceleration) this long before any higher-priority vehicle (``traffic.priority_ranks``) due at the conflicting
item gets there, as drivers at stop signs, yields and left turns wait for a gap instead of cutting in front of
main-road traffic, which then had to brake."""
GAP_HORIZON_S = 12.0
"""... looking at the higher-priority vehicles due at their next item within this time (distance over speed)."""
GAP_MIN_SPEED_MPS = 2.0
"""... counting only vehicles faster than this (a queue standing at a red light is not arriving)."""
CLEAR_MARGIN_M = 1.0
"""A vehicle stops blocking a conflicting item once its rear is this far past their shared zone."""
