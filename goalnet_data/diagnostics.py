"""Warnings on suspicious data, with their likely cause: computed from shard columns (and map context).

Three checks, over vehicle rows (``AgentCategory.is_vehicle``), split into *moving* (speed >= MOVING_MPS) and
*standing* (speed < STANDING_MPS) actors:

- **zero goals among moving vehicles**: a moving vehicle without a goal path has no lane centerline within the
  goal search radius r (App. A.2). Above ``zero_goal_moving_share`` of moving vehicles, the lane map misses
  roads the tracks drive on.
- **zero goals from standing vehicles**: a high zero-goal share overall that comes mostly from vehicles
  standing still but not flagged ``is_parked``: parked cars at the kerb or in parking lots, off the centerlines.
  The likely cause is a source without a parked attribute (nuScenes ``vehicle.parked``), so the build could not
  drop them; they then enter ``Selection.TRAIN`` with a goal-free target.
- **actors far from any lane / a map that does not cover the tracks**: with map context columns
  (:mod:`goalnet_data.map_context`), the distance from each moving vehicle to its nearest local lane
  centerline, and rows whose map window holds no lane at all. Without them, a scene where most moving vehicles
  have zero goals is reported as a map that does not cover its tracks.

:func:`diagnose_dataset` reads only the columns it needs; :func:`diagnose_tables` works on tables (tests).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np
import pyarrow as pa
from numpy.typing import NDArray

from goalnet_data.map_context import MapContextBatch, map_context_batch, nested_points
from goalnet_data.render import has_map_context
from goalnet_data.scene.categories import AgentCategory
from goalnet_data.shards.dataset import ShardDataset
from goalnet_data.shards.tensors import column_values

MOVING_MPS = 1.0
"""A vehicle at or above this speed is moving."""

STANDING_MPS = 0.5
"""A vehicle below this speed stands still."""

_COLUMNS = ("scene_id", "category", "speed_mps", "num_goals", "is_parked")
_LANE_COLUMN = "map_lane_xy"
"""The one map context column the checks read (:func:`nearest_lane_distances` uses only the lane points)."""

READ_ROWS = 8192
"""Rows :func:`diagnose_dataset` counts together (whole record batches): bounds its memory on any shard size."""
_VEHICLE_VALUES = np.array([c.value for c in AgentCategory if c.is_vehicle], dtype=np.int64)


@dataclasses.dataclass(frozen=True)
class Thresholds:
    """When a check warns.

    Attributes:
        zero_goal_moving_share: share of moving vehicles with zero goals.
        zero_goal_share: overall zero-goal share above which its causes are explained.
        standing_cause_share: share of the zero-goal rows that are standing vehicles for that cause to be named.
        far_from_lane_m: a moving vehicle farther than this from every local lane centerline is far.
        far_from_lane_share: share of moving vehicles that are far.
        scene_zero_share: a scene whose moving vehicles have zero goals above this share is listed.
    """

    zero_goal_moving_share: float = 0.10
    zero_goal_share: float = 0.30
    standing_cause_share: float = 0.50
    far_from_lane_m: float = 5.0
    far_from_lane_share: float = 0.05
    scene_zero_share: float = 0.50


@dataclasses.dataclass(frozen=True)
class Finding:
    """One warning: what was seen, the figures, and the likely cause."""

    code: str
    message: str
    cause: str
    count: int
    share: float
    scenes: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        d = dataclasses.asdict(self)
        d["scenes"] = list(self.scenes)
        return d

    def text(self) -> str:
        """One paragraph: the message, then the likely cause."""
        return f"{self.message}. Likely cause: {self.cause}"


@dataclasses.dataclass
class _SceneCounts:
    vehicles: int = 0
    moving: int = 0
    moving_zero: int = 0
    standing: int = 0
    standing_zero: int = 0
    zero: int = 0


@dataclasses.dataclass
class DiagnosticCounts:
    """Additive counts over rows (per scene); :meth:`findings` turns them into warnings."""

    rows: int = 0
    parked_flagged: int = 0
    scenes: dict[str, _SceneCounts] = dataclasses.field(default_factory=dict)
    map_rows: int = 0
    lane_distance_m: dict[str, list[float]] = dataclasses.field(default_factory=dict)
    """Per scene, each moving vehicle's distance to its nearest local lane centerline (inf: none in the window)."""

    def add(
        self,
        table: pa.Table | pa.RecordBatch,
        contexts: Sequence[Any] | Callable[[int], Any] | MapContextBatch | None = None,
    ) -> None:
        """Count a batch of rows (shard columns).

        Args:
            table: the rows.
            contexts: their map contexts, as a sequence, a ``row -> MapContext`` reader (only the moving
                vehicles' are read) or the table's :class:`MapContextBatch` (all rows at once,
                :func:`nearest_lane_distances`); None: no map context.
        """
        if table.num_rows == 0:
            return
        col = {c: column_values(table.column(c)) for c in _COLUMNS if c != "scene_id"}
        speed = np.nan_to_num(col["speed_mps"].astype(np.float64))
        vehicle = np.isin(col["category"].astype(np.int64), _VEHICLE_VALUES)
        zero = col["num_goals"].astype(np.int64) == 0
        moving = vehicle & (speed >= MOVING_MPS)
        standing = vehicle & (speed < STANDING_MPS)
        self.rows += table.num_rows
        self.parked_flagged += int(col["is_parked"].astype(bool).sum())
        names, scene_of = _scene_codes(table.column("scene_id"))
        per_scene = np.stack(
            [
                np.bincount(scene_of, weights=w, minlength=len(names))
                for w in (vehicle, moving, moving & zero, standing, standing & zero, zero)
            ]
        ).astype(np.int64)
        for k, scene in enumerate(names):
            c = self.scenes.setdefault(scene, _SceneCounts())
            c.vehicles += int(per_scene[0, k])
            c.moving += int(per_scene[1, k])
            c.moving_zero += int(per_scene[2, k])
            c.standing += int(per_scene[3, k])
            c.standing_zero += int(per_scene[4, k])
            c.zero += int(per_scene[5, k])
        if contexts is None:
            return
        self.map_rows += table.num_rows
        rows = np.flatnonzero(moving)
        if isinstance(contexts, MapContextBatch):
            distances = nearest_lane_distances(contexts, rows)
        else:
            read = contexts if callable(contexts) else contexts.__getitem__
            distances = np.array([nearest_lane_m(read(i).lane_xy) for i in rows.tolist()], dtype=np.float64)
        owner = scene_of[rows]
        present, first = np.unique(owner, return_index=True)
        for k in present[np.argsort(first)].tolist():  # scenes in order of their first row, distances in row order
            self.lane_distance_m.setdefault(names[k], []).extend(distances[owner == k].tolist())

    def findings(self, thresholds: Thresholds | None = None, search_radius_m: float = 2.0) -> list[Finding]:
        """The warnings these counts call for (an empty list: nothing suspicious)."""
        th = thresholds or DEFAULT_THRESHOLDS
        out: list[Finding] = []
        tot = _SceneCounts()
        for c in self.scenes.values():
            for f in dataclasses.fields(c):
                setattr(tot, f.name, getattr(tot, f.name) + getattr(c, f.name))
        if tot.moving and tot.moving_zero / tot.moving > th.zero_goal_moving_share:
            bad = sorted(
                (s for s, c in self.scenes.items() if c.moving and c.moving_zero / c.moving > th.scene_zero_share),
                key=lambda s: -self.scenes[s].moving_zero,
            )
            out.append(
                Finding(
                    "zero_goals_moving",
                    f"{_pct(tot.moving_zero, tot.moving)} of moving vehicles ({tot.moving_zero} of {tot.moving} rows, "
                    f"speed >= {MOVING_MPS:g} m/s) have zero goals",
                    f"no lane centerline within the goal search radius r = {search_radius_m:g} m of moving vehicles: "
                    "the lane map misses roads they drive on (a map that does not cover the tracks, a wrong map or "
                    "frame for the log, lanes filtered out by lane type)"
                    + (f"; worst scenes: {', '.join(bad[:5])}" if bad else ""),
                    tot.moving_zero,
                    round(tot.moving_zero / tot.moving, 4),
                    tuple(bad),
                )
            )
        if self.rows and tot.zero / self.rows > th.zero_goal_share and tot.zero:
            standing_part = tot.standing_zero / tot.zero
            if standing_part > th.standing_cause_share:
                crowded = sorted(
                    (s for s, c in self.scenes.items() if c.vehicles and c.zero / c.vehicles > 0.8),
                    key=lambda s: -self.scenes[s].zero,
                )
                out.append(
                    Finding(
                        "zero_goals_standing",
                        f"{_pct(tot.zero, self.rows)} of rows have zero goals, and {_pct(tot.standing_zero, tot.zero)} "
                        f"of those are vehicles standing still (speed < {STANDING_MPS:g} m/s) that are not flagged "
                        f"parked ({self.parked_flagged} rows flagged is_parked); moving vehicles: "
                        f"{_pct(tot.moving_zero, tot.moving)} zero goals",
                        (
                            "parked vehicles at the kerb or in parking lots, off the lane centerlines; no row is "
                            "flagged parked, so the source gives no parked attribute (nuScenes vehicle.parked) and "
                            "the build could not drop them"
                            if self.parked_flagged == 0
                            else "vehicles standing off the lanes (parking lots, driveways) that the source does not "
                            "mark parked"
                        )
                        + "; they enter Selection.TRAIN with a goal-free target (evaluation drops them: < 1 m)"
                        + (f"; scenes with > 80 % zero-goal rows: {', '.join(crowded[:5])}" if crowded else ""),
                        tot.standing_zero,
                        round(tot.zero / self.rows, 4),
                        tuple(crowded),
                    )
                )
        distances = {s: np.asarray(d) for s, d in self.lane_distance_m.items()}
        moving_with_map = sum(len(d) for d in distances.values())
        far_scenes = {s: int((d > th.far_from_lane_m).sum()) for s, d in distances.items()}
        moving_far = sum(far_scenes.values())
        moving_no_lane = sum(int(np.isinf(d).sum()) for d in distances.values())
        if moving_with_map:
            far_share = moving_far / moving_with_map
            if far_share > th.far_from_lane_share:
                scenes = tuple(sorted((s for s in far_scenes if far_scenes[s]), key=lambda s: -far_scenes[s]))
                out.append(
                    Finding(
                        "far_from_lane",
                        f"{_pct(moving_far, moving_with_map)} of moving vehicles are more than "
                        f"{th.far_from_lane_m:g} m from every local lane centerline",
                        "the lane map is offset from the tracks (another frame or map version) or lacks the roads "
                        "they drive on" + (f"; worst scenes: {', '.join(scenes[:5])}" if scenes else ""),
                        moving_far,
                        round(far_share, 4),
                        scenes,
                    )
                )
            if moving_no_lane:
                out.append(
                    Finding(
                        "map_not_covering",
                        f"{_pct(moving_no_lane, moving_with_map)} of moving vehicles have no lane at all in "
                        "their map window",
                        "the map does not cover the tracks (a map cropped around part of the log, the wrong map)",
                        moving_no_lane,
                        round(moving_no_lane / moving_with_map, 4),
                    )
                )
        elif tot.moving:
            uncovered = sorted(
                s for s, c in self.scenes.items() if c.moving >= 5 and c.moving_zero / c.moving > th.scene_zero_share
            )
            if uncovered:
                n = sum(self.scenes[s].moving for s in uncovered)
                out.append(
                    Finding(
                        "map_not_covering",
                        f"in {len(uncovered)} scene(s) most moving vehicles have zero goals "
                        f"({', '.join(uncovered[:5])})",
                        "the map does not cover those scenes' tracks (no map context columns here to check the "
                        "distance to the lanes directly)",
                        n,
                        round(n / tot.moving, 4),
                        tuple(uncovered),
                    )
                )
        return out

    def summary(self) -> dict[str, Any]:
        """Figures for reports: shares by cause and per scene."""
        tot = _SceneCounts()
        for c in self.scenes.values():
            for f in dataclasses.fields(c):
                setattr(tot, f.name, getattr(tot, f.name) + getattr(c, f.name))
        other_zero = tot.zero - tot.moving_zero - tot.standing_zero
        return {
            "rows": self.rows,
            "zero_goal_rows": tot.zero,
            "zero_goal_by_cause": {
                "standing vehicles (speed < 0.5 m/s)": tot.standing_zero,
                "moving vehicles (speed >= 1 m/s)": tot.moving_zero,
                "slow vehicles and others": other_zero,
            },
            "moving_vehicle_rows": tot.moving,
            "standing_vehicle_rows": tot.standing,
            "parked_flagged_rows": self.parked_flagged,
            "per_scene": {s: dataclasses.asdict(c) for s, c in sorted(self.scenes.items())},
        }


DEFAULT_THRESHOLDS = Thresholds()


def _pct(part: int, whole: int) -> str:
    return f"{100 * part / whole:.1f} %" if whole else "n/a"


def nearest_lane_m(lanes: Iterable[NDArray[np.float32]]) -> float:
    """Distance from the actor-frame origin to the nearest lane centerline segment (inf: no lane)."""
    best = math.inf
    for lane in lanes:
        p = np.asarray(lane, dtype=np.float64).reshape(-1, 2)
        if len(p) == 1:
            best = min(best, float(np.hypot(*p[0])))
            continue
        a, b = p[:-1], p[1:]
        ab = b - a
        t = np.clip(-(a * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-12), 0.0, 1.0)
        closest = a + t[:, None] * ab
        if len(closest):
            best = min(best, float(np.hypot(closest[:, 0], closest[:, 1]).min()))
    return best


def nearest_lane_distances(batch: MapContextBatch, rows: NDArray[np.integer]) -> NDArray[np.float64]:
    """:func:`nearest_lane_m` of each of ``rows`` of a :class:`MapContextBatch`, without a loop over rows.

    The same float64 arithmetic per segment as :func:`nearest_lane_m` (its values exactly), then minima per lane
    and per row: a lane of one point counts as that point, an empty lane as nothing, a row without lanes is inf.
    """
    rows = np.asarray(rows, dtype=np.int64)
    out = np.full(len(rows), np.inf)
    if not len(rows):
        return out
    lane_off = np.asarray(batch.lane_offsets, dtype=np.int64)
    pt_off = np.asarray(batch.lane_point_offsets, dtype=np.int64)
    lanes_per_row = lane_off[rows + 1] - lane_off[rows]
    lanes = _ranges(lane_off[rows], lanes_per_row)  # the selected rows' lanes, in row order
    owner = np.repeat(np.arange(len(rows)), lanes_per_row)  # position in ``rows`` of each of those lanes
    n_pts = pt_off[lanes + 1] - pt_off[lanes]
    pts = np.asarray(batch.lane_points, dtype=np.float64).reshape(-1, 2)
    single = n_pts == 1
    if single.any():
        p = pts[pt_off[lanes[single]]]
        np.fmin.at(out, owner[single], np.hypot(p[:, 0], p[:, 1]))
    multi = n_pts >= 2
    if multi.any():
        n_seg = n_pts[multi] - 1
        start = _ranges(pt_off[lanes[multi]], n_seg)  # first point of every segment
        a, b = pts[start], pts[start + 1]
        ab = b - a
        t = np.clip(-(a * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-12), 0.0, 1.0)
        closest = a + t[:, None] * ab
        np.fmin.at(out, np.repeat(owner[multi], n_seg), np.hypot(closest[:, 0], closest[:, 1]))
    return out


def _ranges(starts: NDArray[np.int64], counts: NDArray[np.int64]) -> NDArray[np.int64]:
    """``concatenate([arange(s, s + c) for s, c in zip(starts, counts)])`` without the loop."""
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    first = np.repeat(starts - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
    out: NDArray[np.int64] = first + np.arange(total, dtype=np.int64)
    return out


def _contexts(table: pa.Table) -> MapContextBatch | None:
    """The table's map context as flat arrays (None: a shard without map context columns)."""
    return map_context_batch(table) if has_map_context(table.column_names) else None


def diagnose_tables(tables: Iterable[pa.Table | pa.RecordBatch]) -> DiagnosticCounts:
    """Counts over tables of shard rows (their map context used when present)."""
    counts = DiagnosticCounts()
    for t in tables:
        table = t if isinstance(t, pa.Table) else pa.Table.from_batches([t])
        counts.add(table, _contexts(table))
    return counts


def search_radius_of(dataset: ShardDataset) -> float:
    """The goal search radius r the dataset was built with (the paper's 2 m when the manifest lacks it)."""
    goals = dataset.manifest.raw.get("pipeline", {}).get("config", {}).get("features", {}).get("goals", {})
    value = goals.get("search_radius_m", 2.0) if isinstance(goals, dict) else 2.0
    return float(value) if isinstance(value, int | float) else 2.0


def diagnose_dataset(dataset: ShardDataset) -> DiagnosticCounts:
    """Counts over a whole dataset, reading only the columns the checks use (every shard through open_shard).

    The record batches of a shard are counted together, up to :data:`READ_ROWS` rows at a time (the counts are
    additive: the same as batch by batch), and of the map context only the lane points are read.
    """
    counts = DiagnosticCounts()
    for index, info in enumerate(dataset.shards):
        names = dataset.open_shard(index).schema.names
        lanes = _LANE_COLUMN in names and has_map_context(names)
        wanted = [n for n in names if n in _COLUMNS or (lanes and n == _LANE_COLUMN)]
        options = pa.ipc.IpcReadOptions(included_fields=[names.index(n) for n in wanted])
        with dataset.location.filesystem.open_input_file(dataset.shard_path(info)) as fh:
            reader = pa.ipc.open_file(fh, options=options)
            group: list[pa.RecordBatch] = []
            rows = 0
            for b in range(reader.num_record_batches):
                batch = reader.get_batch(b)
                group.append(batch)
                rows += batch.num_rows
                if rows >= READ_ROWS or b == reader.num_record_batches - 1:
                    _count_group(counts, pa.Table.from_batches(group), lanes)
                    group, rows = [], 0
    return counts


def _count_group(counts: DiagnosticCounts, table: pa.Table, lanes: bool) -> None:
    counts.add(table, lane_batch(table) if lanes else None)


def lane_batch(table: pa.Table | pa.RecordBatch) -> MapContextBatch:
    """A :class:`MapContextBatch` with only the lane points of ``table`` (its other fields empty).

    What :func:`nearest_lane_distances` reads, from the ``map_lane_xy`` column alone.
    """
    lane_off, lane_pt_off, lane_pts = nested_points(table.column(_LANE_COLUMN))
    none = np.zeros(table.num_rows + 1, dtype=np.int64)
    return MapContextBatch(
        lane_points=lane_pts,
        lane_point_offsets=lane_pt_off,
        lane_offsets=lane_off,
        lane_type=np.zeros(len(lane_pt_off) - 1, dtype=np.int8),
        lane_is_intersection=np.zeros(len(lane_pt_off) - 1, dtype=bool),
        lane_light=np.zeros(len(lane_pt_off) - 1, dtype=np.int8),
        control_xy=np.zeros((0, 2, 2), dtype=np.float32),
        control_kind=np.zeros(0, dtype=np.int8),
        control_offsets=none,
        polygon_points=np.zeros((0, 2), dtype=np.float32),
        polygon_point_offsets=np.zeros(1, dtype=np.int64),
        polygon_kind=np.zeros(0, dtype=np.int8),
        polygon_offsets=none,
    )


def _scene_codes(column: pa.Array | pa.ChunkedArray) -> tuple[list[str], NDArray[np.int64]]:
    """(the sorted distinct scene ids, each row's index into them)."""
    values = [str(v) for v in column.to_pylist()]
    names = sorted(set(values))
    index = {name: k for k, name in enumerate(names)}
    return names, np.fromiter((index[v] for v in values), dtype=np.int64, count=len(values))


def dataset_findings(dataset: ShardDataset, thresholds: Thresholds | None = None) -> list[Finding]:
    """The warnings for a dataset (reads the few columns the checks use)."""
    return diagnose_dataset(dataset).findings(thresholds, search_radius_m=search_radius_of(dataset))
