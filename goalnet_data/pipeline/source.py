"""What a source adapter hands the build: scenes with sample ids and the rows to build.

A source is an object with ``name``, ``describe()``, ``scene_keys()`` and ``load(key)``; it is sent to worker
processes, so it must be cheap to copy (paths and small indexes, no open files).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from goalnet_data.scene.categories import AgentCategory
from goalnet_data.scene.scene import Scene


@dataclasses.dataclass(frozen=True)
class SourceScene:
    """One scene ready for feature computation.

    Attributes:
        scene: the scene.
        sample_ids: (T,) sample id of each frame.
        targets: (T, A) bool, build a row for agent a at frame t.
        split: split name written into the rows.
        report: optional JSON-ready ingest report of this input (kept in the manifest under ``ingest_reports``).
    """

    scene: Scene
    sample_ids: tuple[str, ...]
    targets: NDArray[np.bool_]
    split: str
    report: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        """Check shapes."""
        t, a = self.scene.tracks.num_frames, self.scene.tracks.num_agents
        if len(self.sample_ids) != t:
            raise ValueError(f"scene {self.scene.scene_id}: {len(self.sample_ids)} sample ids for {t} frames")
        if self.targets.shape != (t, a):
            raise ValueError(f"scene {self.scene.scene_id}: targets must be ({t}, {a}), got {self.targets.shape}")


class SceneSource(Protocol):
    """A source of scenes for :func:`goalnet_data.pipeline.build.build_dataset`."""

    name: str

    def describe(self) -> dict[str, Any]:
        """JSON-ready description for the manifest: source kind, version, split, inputs and their fingerprint."""
        ...

    def scene_keys(self) -> list[str]:
        """Keys of the scenes to build, in build order."""
        ...

    def load(self, key: str) -> SourceScene:
        """Load one scene; raise :class:`goalnet_data.errors.GoalnetError` for bad input."""
        ...


def default_targets(scene: Scene, include_parked: bool = False) -> NDArray[np.bool_]:
    """App. B.1 selection: vehicles observed at the frame, not the ego, not parked (unless asked).

    Returns:
        (T, A) bool.
    """
    tr = scene.tracks
    vehicle = np.array([AgentCategory(int(c)).is_vehicle for c in tr.category], dtype=bool)
    ok = tr.valid & vehicle[:, None] & ~tr.is_ego[:, None]
    if not include_parked:
        ok &= ~tr.parked
    out: NDArray[np.bool_] = ok.T.copy()
    return out
