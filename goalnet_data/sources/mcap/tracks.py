"""Tracked-object snapshots -> :class:`~goalnet_data.scene.AgentTracks` on the scene's frames.

**Frames.** A snapshot's time is the median of its entities' times (an entity's ``timestamp`` when non-zero,
else the message ``log_time``), in microseconds; snapshots with the same time are one snapshot. The scene's
frames are the snapshots picked greedily on the sample cadence: the first snapshot, then each snapshot at
least ``sample_step_s - select_tolerance_s`` after the last pick (2 Hz logs: every snapshot; 10 Hz logs:
every 5th). Box centre, heading and size at a frame are the snapshot's own values, never interpolated; the
pipeline's history and future are then sampled from the frames by :mod:`goalnet_data.samples` (a frame within
``TimingConfig.match_tolerance_s`` of a wanted time, else linear interpolation between valid frames at most
``TimingConfig.max_gap_s`` apart). The ego comes from ``/tf`` at the frame times (see :mod:`.transforms`).

**Identity.** Entities are grouped by id. An id with at most one entity per snapshot is one track, split
only where the category changes or the box jumps farther than ``gate_base_m + max_speed_mps * dt``. An id
with two or more entities in some snapshot is an **id collision** (nuscenes2mcap writes 4-character ids):
its entities are associated snapshot by snapshot to sub-tracks by a constant-velocity prediction (before a
velocity is known, a vehicle must move forward along its heading), accepting a pairing only when it is
mutually nearest, within the gate, of the same category, and unambiguous (every
other candidate at least ``ambiguity_ratio`` times and ``ambiguity_margin_m`` farther); anything else ends
the sub-track and starts a new one. Two entities of one snapshot never share a track (by construction), and
across snapshots a doubtful pairing fragments a track rather than joining two objects; what cannot be told
apart is an object missed at one snapshot while another with its id appears where it was predicted (or,
before a velocity is known, ahead of it). Sub-tracks of an id are called ``<id>#1``, ``<id>#2``, ... in order
of appearance.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from typing import Any

import numpy as np
from numpy.typing import NDArray

from goalnet_data.limits import DEFAULT_LIMITS, check_track_size
from goalnet_data.scene.categories import AgentCategory
from goalnet_data.scene.screen import quaternion_flags
from goalnet_data.scene.tracks import AgentTracks
from goalnet_data.sources.mcap import contract as C
from goalnet_data.sources.mcap.collect import Snapshots, Transforms
from goalnet_data.sources.mcap.transforms import FrameTree, to_world, yaw_from_quaternion
from goalnet_data.sources.nuscenes.categories import category_from_nuscenes

Array = NDArray[np.float64]
IntArray = NDArray[np.int64]

EGO_ID = "ego"


@dataclasses.dataclass(frozen=True)
class TrackConfig:
    """How snapshots become tracks (all of it goes into the build fingerprint).

    Attributes:
        sample_step_s: frame cadence (the pipeline's 2 Hz sample grid).
        select_tolerance_s: a snapshot this much early still counts as the next frame.
        gate_base_m: association gate at zero time difference, metres.
        gate_speed_mps: growth of the gate per second for a sub-track with a velocity estimate.
        max_speed_mps: growth of the gate without one; jumps faster than this split a track.
        max_walk_speed_mps: growth of the gate without a velocity for non-vehicles.
        reverse_allowance_m: how far behind its last box a vehicle without a velocity may be found.
        lateral_base_m: how far sideways of its heading a vehicle without a velocity may be found ...
        lateral_per_m: ... plus this much per metre ahead.
        ambiguity_ratio: the runner-up must be this many times farther than the best pairing.
        ambiguity_margin_m: ... and at least this much farther.
        track_gap_s: a colliding id's sub-track unseen for longer than this ends.
        tf_match_tolerance_s: a transform this close to a wanted time is taken as is.
        tf_max_gap_s: transforms at most this far apart are interpolated.
        ego_length_m: ego box length (not in /tf).
        ego_width_m: ego box width.
    """

    sample_step_s: float = 0.5
    select_tolerance_s: float = 0.05
    gate_base_m: float = 3.0
    gate_speed_mps: float = 3.0
    max_speed_mps: float = 40.0
    max_walk_speed_mps: float = 4.0
    reverse_allowance_m: float = 0.5
    lateral_base_m: float = 1.5
    lateral_per_m: float = 0.3
    ambiguity_ratio: float = 2.0
    ambiguity_margin_m: float = 1.0
    track_gap_s: float = 1.5
    tf_match_tolerance_s: float = 0.05
    tf_max_gap_s: float = 1.0
    ego_length_m: float = 4.08
    ego_width_m: float = 1.73

    def __post_init__(self) -> None:
        """Check ranges."""
        if not (self.sample_step_s > 0 and 0 <= self.select_tolerance_s < self.sample_step_s):
            raise ValueError("TrackConfig needs sample_step_s > 0 and 0 <= select_tolerance_s < sample_step_s")
        if min(self.gate_base_m, self.gate_speed_mps, self.max_speed_mps, self.ambiguity_margin_m) < 0:
            raise ValueError("TrackConfig gates and margins must be >= 0")
        if self.ambiguity_ratio < 1 or not self.track_gap_s > 0 or not self.tf_max_gap_s > 0:
            raise ValueError("TrackConfig needs ambiguity_ratio >= 1, track_gap_s > 0 and tf_max_gap_s > 0")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready."""
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class TrackResult:
    """Tracks of one log (window) and what happened on the way.

    Attributes:
        tracks: the tracks on the selected frames (the ego last, if any).
        snapshot_times_us: (S,) distinct snapshot times, ascending.
        report: JSON-ready counts (snapshots, frames, collisions, unresolved frames, ...).
        bad_quaternion: (A,) bool, agents with a cube orientation that is not a unit quaternion at a frame
            (for :func:`goalnet_data.scene.screen.screen_tracks`); None: not checked.
    """

    tracks: AgentTracks
    snapshot_times_us: IntArray
    report: dict[str, Any]
    bad_quaternion: NDArray[np.bool_] | None = None


def select_frames(times_us: IntArray, step_us: int, tolerance_us: int) -> NDArray[np.bool_]:
    """Greedy cadence pick over ascending ``times_us`` (S,): (S,) bool (see the module docstring)."""
    keep = np.zeros(len(times_us), dtype=bool)
    last: int | None = None
    for i, t in enumerate(times_us.tolist()):
        if last is None or t - last >= step_us - tolerance_us:
            keep[i] = True
            last = t
    return keep


def _snapshot_times(snap: Snapshots) -> tuple[IntArray, IntArray]:
    """(S',) distinct snapshot times in µs and (E,) the distinct-snapshot index of each entity."""
    s = len(snap.log_time_ns)
    med = snap.log_time_ns.astype(np.float64)
    if snap.num_entities:
        order = np.argsort(snap.entity_snapshot, kind="stable")
        es = snap.entity_snapshot[order]
        bounds = np.flatnonzero(np.diff(es)) + 1
        groups = np.split(snap.entity_time_ns[order].astype(np.float64), bounds)
        first = es[np.concatenate([[0], bounds])]
        med[first] = [float(np.median(g)) for g in groups]
    times_us = np.round(med / 1000.0).astype(np.int64)
    uniq, inverse = np.unique(times_us, return_inverse=True)
    return uniq, inverse.reshape(s)[snap.entity_snapshot] if s else np.zeros(0, np.int64)


def _split_unique(t_us: IntArray, xy: Array, cat: IntArray, cfg: TrackConfig) -> IntArray:
    """Sub-track number (0, 1, ...) per observation of an id with one entity per snapshot (time-sorted)."""
    if len(t_us) < 2:
        return np.zeros(len(t_us), np.int64)
    dt = np.diff(t_us) / 1e6
    jump = np.hypot(*np.diff(xy, axis=0).T)
    brk = (jump > cfg.gate_base_m + cfg.max_speed_mps * dt) | (np.diff(cat) != 0)
    return np.concatenate([[0], np.cumsum(brk)]).astype(np.int64)


def _associate(
    t_us: IntArray, xy: Array, yaw: Array, cat: IntArray, vehicle: NDArray[np.bool_], cfg: TrackConfig
) -> IntArray:
    """Sub-track number per observation of a colliding id (time-sorted; see the module docstring).

    A sub-track seen once has no velocity; for a vehicle, a candidate must then lie ahead along its heading
    (at most ``reverse_allowance_m`` behind, within ``lateral_base_m + lateral_per_m * along`` sideways) so that
    a convoy at 2 Hz does not alias onto the car behind, and it must continue in the id's next snapshot (else
    it ends). Objects moving about their spacing per snapshot cannot be told apart: their tracks fragment.
    """
    n = len(t_us)
    label = np.full(n, -1, np.int64)
    # active sub-tracks: [label, last_t_us, x, y, vx, vy, has_velocity, category, yaw, vehicle]
    active: list[list[Any]] = []
    next_label = 0
    bounds = np.flatnonzero(np.diff(t_us)) + 1
    for rows in np.split(np.arange(n), bounds):
        t = int(t_us[rows[0]])
        active = [a for a in active if (t - a[1]) / 1e6 <= cfg.track_gap_s]
        k, m = len(active), len(rows)
        accepted: dict[int, int] = {}
        ended: set[int] = set()
        if k:
            d = np.full((k, m), np.inf)
            for i, a in enumerate(active):
                dt = (t - a[1]) / 1e6
                px, py = a[2] + a[4] * dt, a[3] + a[5] * dt
                speed = cfg.gate_speed_mps if a[6] else (cfg.max_speed_mps if a[9] else cfg.max_walk_speed_mps)
                gate = cfg.gate_base_m + speed * dt
                dx, dy = xy[rows, 0] - px, xy[rows, 1] - py
                dist = np.hypot(dx, dy)
                ok = (dist <= gate) & (cat[rows] == a[7])
                if a[9] and not a[6]:
                    c, s_ = np.cos(a[8]), np.sin(a[8])
                    along, side = dx * c + dy * s_, -dx * s_ + dy * c
                    ok &= (along >= -cfg.reverse_allowance_m) & (
                        np.abs(side) <= cfg.lateral_base_m + cfg.lateral_per_m * np.abs(along)
                    )
                d[i, ok] = dist[ok]
            for i in range(k):
                j = int(np.argmin(d[i]))
                best = d[i, j]
                if not np.isfinite(best):
                    continue
                if int(np.argmin(d[:, j])) != i:
                    ended.add(i)
                    continue
                bar = max(best * cfg.ambiguity_ratio, best + cfg.ambiguity_margin_m)
                others = np.concatenate([np.delete(d[i], j), np.delete(d[:, j], i)])
                if (others < bar).any():
                    ended.add(i)
                    continue
                accepted[i] = j
        taken = set(accepted.values())
        survivors: list[list[Any]] = []
        for i, a in enumerate(active):
            if i in accepted:
                r = rows[accepted[i]]
                dt = (t - a[1]) / 1e6
                vx, vy = (xy[r, 0] - a[2]) / dt, (xy[r, 1] - a[3]) / dt
                label[r] = a[0]
                survivors.append([a[0], t, xy[r, 0], xy[r, 1], vx, vy, True, a[7], yaw[r], a[9]])
            elif i not in ended and a[6]:  # a sub-track without a velocity must continue in the next snapshot
                survivors.append(a)
        for j in range(m):
            if j not in taken:
                r = rows[j]
                label[r] = next_label
                row = [next_label, t, xy[r, 0], xy[r, 1], 0.0, 0.0, False, int(cat[r]), yaw[r], bool(vehicle[r])]
                survivors.append(row)
                next_label += 1
        active = survivors
    return label


def build_tracks(
    snap: Snapshots,
    transforms: Transforms,
    cfg: TrackConfig,
    core_us: tuple[int | None, int | None] = (None, None),
    path: str = "",
) -> tuple[TrackResult, NDArray[np.bool_]]:
    """Tracks on the selected frames of ``snap`` (see the module docstring).

    Args:
        snap: the snapshots.
        transforms: ``/tf`` transforms (entity frames and the ego).
        cfg: :class:`TrackConfig`.
        core_us: [start, end) of the frames that get samples (a window's core); None: unbounded.
        path: the log, for error messages.

    Returns:
        ``(result, sample_frames)``: :class:`TrackResult` and (T,) bool, the frames inside ``core_us``.
    """
    tree = FrameTree(transforms, C.WORLD_FRAME, round(cfg.tf_match_tolerance_s * 1e9), round(cfg.tf_max_gap_s * 1e9))
    report: dict[str, Any] = {}
    # --- world poses ----------------------------------------------------------------------------------------
    e = snap.num_entities
    xy = np.zeros((e, 2))
    yaw = np.zeros(e)
    resolved = np.zeros(e, dtype=bool)
    unresolved: dict[str, int] = {}
    for f, name in enumerate(snap.frame_ids):
        rows = np.flatnonzero(snap.entity_frame == f)
        if name == C.WORLD_FRAME:
            xy[rows] = snap.pose[rows, :2]
            yaw[rows] = yaw_from_quaternion(snap.pose[rows, 3:])
            resolved[rows] = True
            continue
        wxy, wyaw, ok = to_world(tree, name, snap.entity_time_ns[rows], snap.pose[rows])
        xy[rows], yaw[rows], resolved[rows] = wxy, wyaw, ok
        if (~ok).any():
            unresolved[name or "<empty frame_id>"] = int((~ok).sum())
    finite = np.isfinite(xy).all(axis=1) & np.isfinite(yaw) & np.isfinite(snap.size[:, :2]).all(axis=1)
    report["entities_non_finite"] = int((resolved & ~finite).sum())
    use = resolved & finite
    report["unresolved_frames"] = unresolved
    # --- snapshot times and identity ------------------------------------------------------------------------
    snap_times, ent_snap = _snapshot_times(snap)
    cat_codes = np.array([category_from_nuscenes(c).value for c in snap.category_names] or [0], np.int64)
    raw_cat = snap.category.astype(np.int64)  # name index: a change of name splits
    is_vehicle = np.array([AgentCategory(int(k)).is_vehicle for k in cat_codes], dtype=bool)
    rows_all = np.flatnonzero(use)
    order = rows_all[np.lexsort((ent_snap[rows_all], snap.entity_id[rows_all]))]
    ids_sorted = snap.entity_id[order]
    id_bounds = np.flatnonzero(np.diff(ids_sorted)) + 1
    track_of = np.full(e, -1, np.int64)
    names: list[str] = []
    colliding_ids = 0
    collision_snaps: set[int] = set()
    collision_entities = 0
    split_ids = 0
    for rows in np.split(order, id_bounds) if len(order) else []:
        s_idx = ent_snap[rows]
        t_us = snap_times[s_idx]
        dup = np.diff(s_idx) == 0
        if dup.any():
            colliding_ids += 1
            counts = Counter(s_idx.tolist())
            hit = [s for s, c in counts.items() if c > 1]
            collision_snaps.update(hit)
            collision_entities += sum(counts[s] for s in hit)
            sub = _associate(t_us, xy[rows], yaw[rows], raw_cat[rows], is_vehicle[snap.category[rows]], cfg)
        else:
            sub = _split_unique(t_us, xy[rows], raw_cat[rows], cfg)
        raw_id = snap.ids[int(snap.entity_id[rows[0]])]
        n_sub = int(sub.max()) + 1
        if n_sub > 1:
            split_ids += 1
        base = len(names)
        names.extend([raw_id] if n_sub == 1 else [f"{raw_id}#{k + 1}" for k in range(n_sub)])
        track_of[rows] = base + sub
    report["snapshots"] = len(snap.log_time_ns)
    report["distinct_snapshot_times"] = len(snap_times)
    report["entities"] = e
    report["entity_ids"] = len(snap.ids)
    report["id_collisions"] = {
        "colliding_ids": colliding_ids,
        "snapshots_with_collisions": len(collision_snaps),
        "entities_in_collisions": collision_entities,
        "ids_split_into_several_tracks": split_ids,
        "tracks": len(names),
    }
    # --- frames ---------------------------------------------------------------------------------------------
    pick = select_frames(snap_times, round(cfg.sample_step_s * 1e6), round(cfg.select_tolerance_s * 1e6))
    frame_times = snap_times[pick]
    frame_of_snap = np.cumsum(pick) - 1
    at_frame = use & pick[ent_snap] if e else use
    rows = np.flatnonzero(at_frame)
    fr = frame_of_snap[ent_snap[rows]]
    tk = track_of[rows]
    present = np.unique(tk)
    remap = np.full(len(names), -1, np.int64)
    first_t = np.full(len(names), np.iinfo(np.int64).max)
    np.minimum.at(first_t, tk, fr)
    ordered = present[np.lexsort((np.array(names, dtype=object)[present].astype(str), first_t[present]))]
    remap[ordered] = np.arange(len(ordered))
    a = len(ordered)
    t = len(frame_times)
    report["frames"] = t
    report["tracks_without_frames"] = len(names) - a
    check_track_size(a + 1, t, DEFAULT_LIMITS, path, "tracked objects")  # before the dense (A, T) arrays
    ego = _ego(tree, frame_times, cfg)
    n = a + (1 if ego is not None else 0)
    shape = (n, t)
    fields = {k: np.zeros(shape) for k in ("x", "y", "yaw", "length", "width")}
    valid = np.zeros(shape, dtype=bool)
    parked = np.zeros(shape, dtype=bool)
    category = np.zeros(n, np.int8)
    ai = remap[tk]
    fields["x"][ai, fr] = xy[rows, 0]
    fields["y"][ai, fr] = xy[rows, 1]
    fields["yaw"][ai, fr] = yaw[rows]
    fields["length"][ai, fr] = snap.size[rows, 0]
    fields["width"][ai, fr] = snap.size[rows, 1]
    valid[ai, fr] = True
    parked[ai, fr] = snap.parked[rows]
    category[ai] = cat_codes[snap.category[rows]] if len(rows) else category[ai]
    ids = _unique([names[k] for k in ordered])
    is_ego = np.zeros(n, dtype=bool)
    if ego is not None:
        ex, ey, eyaw, evalid = ego
        for k, arr in (("x", ex), ("y", ey), ("yaw", eyaw)):
            fields[k][a] = arr
        fields["length"][a] = cfg.ego_length_m
        fields["width"][a] = cfg.ego_width_m
        valid[a] = evalid
        category[a] = AgentCategory.CAR.value
        is_ego[a] = True
        taken = set(ids)
        ego_id = EGO_ID
        while ego_id in taken:
            ego_id += "#ego"
        ids.append(ego_id)
        report["ego_frames"] = int(evalid.sum())
    else:
        report["ego_frames"] = 0
    report["entities_without_category"] = int(np.sum(np.array(snap.category_names, dtype=object)[snap.category] == ""))
    tracks = AgentTracks(
        ids=np.array(ids, dtype=np.str_),
        category=category,
        timestamps_us=frame_times,
        valid=valid,
        parked=parked,
        is_ego=is_ego,
        **fields,
    )
    lo, hi = core_us
    core = np.ones(t, dtype=bool)
    if lo is not None:
        core &= frame_times >= lo
    if hi is not None:
        core &= frame_times < hi
    bad_q = quaternion_flags(snap.pose[rows, 3:], ai, n)
    return TrackResult(tracks, snap_times, report, bad_q), core


def _unique(names: list[str]) -> list[str]:
    """``names`` with later repeats suffixed ``~2``, ``~3``, ... (a raw id may look like a sub-track name)."""
    seen: set[str] = set()
    out = []
    for n in names:
        m, k = n, 1
        while m in seen:
            k += 1
            m = f"{n}~{k}"
        seen.add(m)
        out.append(m)
    return out


def _ego(tree: FrameTree, times_us: IntArray, cfg: TrackConfig) -> tuple[Array, Array, Array, NDArray[np.bool_]] | None:
    """Ego x, y, yaw and valid at ``times_us`` from ``map -> base_link``, or None without such a link."""
    if C.EGO_FRAME not in tree.links or not len(times_us):
        return None
    pose = np.zeros((len(times_us), 7))
    pose[:, 6] = 1.0
    xy, yaw, ok = to_world(tree, C.EGO_FRAME, times_us * 1000, pose)
    if not ok.any():
        return None
    return xy[:, 0], xy[:, 1], yaw, ok
