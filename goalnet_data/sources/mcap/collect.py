"""Decoded Foxglove messages -> compact arrays (the hot loop of the ingest).

:class:`Collector` walks ``SceneUpdate`` entities and ``FrameTransform`` messages and appends their fields
to typed ``array`` buffers; :class:`Snapshots` and :class:`Transforms` are the numpy views handed on.
"""

from __future__ import annotations

import dataclasses
from array import array
from collections import Counter
from typing import Any

import numpy as np
from numpy.typing import NDArray

from goalnet_data.errors import InputLimitError
from goalnet_data.limits import DEFAULT_LIMITS, InputLimits, short
from goalnet_data.sources.mcap import contract as C


@dataclasses.dataclass(frozen=True)
class Snapshots:
    """Tracked-object entities of S snapshots (messages), E entities in all.

    Attributes:
        log_time_ns: (S,) int64 message log times, in file order.
        entity_snapshot: (E,) int32 snapshot index of each entity.
        entity_time_ns: (E,) int64 entity time: its ``timestamp`` when non-zero, else the message ``log_time``.
        entity_id: (E,) int32 index into ``ids``.
        ids: distinct entity ids.
        entity_frame: (E,) int32 index into ``frame_ids``.
        frame_ids: distinct frame ids.
        pose: (E, 7) float64 [x, y, z, qx, qy, qz, qw] in the entity's frame.
        size: (E, 3) float64 [length, width, height].
        category: (E,) int32 index into ``category_names`` ("" when the metadata has no category).
        category_names: distinct category names.
        parked: (E,) bool, metadata ``parked`` is true.
    """

    log_time_ns: NDArray[np.int64]
    entity_snapshot: NDArray[np.int32]
    entity_time_ns: NDArray[np.int64]
    entity_id: NDArray[np.int32]
    ids: tuple[str, ...]
    entity_frame: NDArray[np.int32]
    frame_ids: tuple[str, ...]
    pose: NDArray[np.float64]
    size: NDArray[np.float64]
    category: NDArray[np.int32]
    category_names: tuple[str, ...]
    parked: NDArray[np.bool_]

    @property
    def num_entities(self) -> int:
        """E."""
        return len(self.entity_id)


@dataclasses.dataclass(frozen=True)
class Transforms:
    """Frame transforms, N in all: ``parent_from_child`` at each time.

    Attributes:
        time_ns: (N,) int64 transform time (its timestamp when non-zero, else the message log time).
        parent: (N,) int32 index into ``frame_ids``.
        child: (N,) int32 index into ``frame_ids``.
        frame_ids: distinct frame ids.
        translation: (N, 3) float64.
        rotation: (N, 4) float64 quaternion [x, y, z, w] (Foxglove order).
    """

    time_ns: NDArray[np.int64]
    parent: NDArray[np.int32]
    child: NDArray[np.int32]
    frame_ids: tuple[str, ...]
    translation: NDArray[np.float64]
    rotation: NDArray[np.float64]


class Interner:
    """Strings -> dense indices in order of first appearance."""

    def __init__(self) -> None:
        self.index: dict[str, int] = {}

    def __call__(self, s: str) -> int:
        """The index of ``s`` (new strings get the next one)."""
        k = self.index.get(s)
        if k is None:
            k = self.index[s] = len(self.index)
        return k

    def values(self) -> tuple[str, ...]:
        """The strings, by index."""
        return tuple(self.index)


class Collector:
    """Accumulates decoded messages into compact arrays (the hot loop of the ingest)."""

    def __init__(self, path: str = "", limits: InputLimits = DEFAULT_LIMITS) -> None:
        self.path = path
        self.min_ns = limits.min_timestamp_us * 1000
        self.max_ns = limits.max_timestamp_us * 1000
        self.log_times = array("q")
        self.snap = array("i")
        self.times = array("q")
        self.eid = array("i")
        self.frame = array("i")
        self.pose = array("d")
        self.size = array("d")
        self.cat = array("i")
        self.parked = array("b")
        self.ids = Interner()
        self.frames = Interner()
        self.cats = Interner()
        self.tf_time = array("q")
        self.tf_parent = array("i")
        self.tf_child = array("i")
        self.tf_frames = Interner()
        self.tf_vals = array("d")
        self.counters: Counter[str] = Counter()

    def scene_update(self, msg: Any, log_time: int) -> None:
        """Append one decoded ``foxglove.SceneUpdate`` (a snapshot) received at ``log_time`` ns."""
        s = len(self.log_times)
        self.log_times.append(log_time)
        ids, frames, cats, counters = self.ids, self.frames, self.cats, self.counters
        pose_ext, size_ext = self.pose.extend, self.size.extend
        no_cube = 0
        n = 0
        for e in msg.entities:
            cubes = e.cubes
            if not cubes:
                no_cube += 1
                continue
            c = cubes[0]
            pose = c.pose
            p, q, sz = pose.position, pose.orientation, c.size
            pose_ext((p.x, p.y, p.z, q.x, q.y, q.z, q.w))
            size_ext((sz.x, sz.y, sz.z))
            ts = e.timestamp
            t = ts.seconds * 1_000_000_000 + ts.nanos
            if t and not self.min_ns <= t <= self.max_ns:
                self._bad_time(f"message at log_time {log_time}, entity {short(e.id)}", "timestamp", t)
            self.times.append(t if t else log_time)
            self.eid.append(ids(e.id))
            self.frame.append(frames(e.frame_id))
            category, parked = "", False
            for kv in e.metadata:
                if kv.key == C.CATEGORY_KEY:
                    category = kv.value
                elif kv.key == C.PARKED_KEY:
                    v = kv.value.strip().lower()
                    parked = v == "true"
                    if v not in ("true", "false"):
                        counters["entities_bad_parked_value"] += 1
            self.cat.append(cats(category))
            self.parked.append(parked)
            n += 1
        self.snap.extend([s] * n)
        counters["entities"] += n
        if no_cube:
            counters["entities_without_cube"] += no_cube
        if msg.deletions:
            counters["deletions_ignored"] += len(msg.deletions)

    def frame_transform(self, tf: Any, log_time: int) -> None:
        """Append one decoded ``foxglove.FrameTransform`` received at ``log_time`` ns."""
        ts = tf.timestamp
        t = ts.seconds * 1_000_000_000 + ts.nanos
        if t and not self.min_ns <= t <= self.max_ns:
            self._bad_time(f"transform message at log_time {log_time}", "timestamp", t)
        self.tf_time.append(t if t else log_time)
        self.tf_parent.append(self.tf_frames(tf.parent_frame_id))
        self.tf_child.append(self.tf_frames(tf.child_frame_id))
        tr, rot = tf.translation, tf.rotation
        self.tf_vals.extend((tr.x, tr.y, tr.z, rot.x, rot.y, rot.z, rot.w))

    def check_log_time(self, log_time: int, record: str) -> None:
        """Raise :class:`InputLimitError` for a message log time outside the limits' range."""
        if not self.min_ns <= log_time <= self.max_ns:
            self._bad_time(record, "log_time", log_time)

    def _bad_time(self, record: str, field: str, t: int) -> None:
        raise InputLimitError(
            self.path, record, field, f"timestamp {t} ns outside [{self.min_ns}, {self.max_ns}] ns"
        )

    def snapshots(self) -> Snapshots:
        """What was collected of the snapshots, as arrays."""
        e = len(self.eid)
        return Snapshots(
            log_time_ns=np.frombuffer(self.log_times, dtype=np.int64).copy(),
            entity_snapshot=np.frombuffer(self.snap, dtype=np.int32).copy(),
            entity_time_ns=np.frombuffer(self.times, dtype=np.int64).copy(),
            entity_id=np.frombuffer(self.eid, dtype=np.int32).copy(),
            ids=self.ids.values(),
            entity_frame=np.frombuffer(self.frame, dtype=np.int32).copy(),
            frame_ids=self.frames.values(),
            pose=np.frombuffer(self.pose, dtype=np.float64).reshape(e, 7).copy(),
            size=np.frombuffer(self.size, dtype=np.float64).reshape(e, 3).copy(),
            category=np.frombuffer(self.cat, dtype=np.int32).copy(),
            category_names=self.cats.values(),
            parked=np.frombuffer(self.parked, dtype=np.int8).astype(bool),
        )

    def transforms(self) -> Transforms:
        """What was collected of the transforms, as arrays."""
        n = len(self.tf_time)
        vals = np.frombuffer(self.tf_vals, dtype=np.float64).reshape(n, 7)
        return Transforms(
            time_ns=np.frombuffer(self.tf_time, dtype=np.int64).copy(),
            parent=np.frombuffer(self.tf_parent, dtype=np.int32).copy(),
            child=np.frombuffer(self.tf_child, dtype=np.int32).copy(),
            frame_ids=self.tf_frames.values(),
            translation=vals[:, :3].copy(),
            rotation=vals[:, 3:].copy(),
        )
