"""NuScenesReader: a nuScenes dataroot (v1.0 tables + map expansion v1.3) -> :class:`Scene` records.

No nuscenes-devkit. Construction reads the prediction tables once (streaming) and indexes samples and
annotations by scene. Measured on a trainval-sized synthetic version (1.6 M annotations in 992 MB, 2.6 M
sample_data and ego_pose rows in 1.8 GB): 16-32 s for the annotation tables alone, about 64 s with the
sensor tables on a busy machine, peak 398 MiB resident either way (``with_ego=False`` skips the sensor
tables). Scenes are then built from
small per-scene tables:

- in one process: ``reader.load_scene(token)``;
- in a process pool: the parent calls ``reader.scene_tables(token)`` (plain arrays and strings, a few
  hundred kB) and each worker calls :func:`build_scene` with ``load_map_cached(dataroot, map_name)``
  (parsed once per worker and map), so workers never re-read the tables.

Scene construction: one frame per keyframe sample in ``next`` order (``timestamps_us`` = sample
timestamps, which must increase strictly); one agent per instance annotated in the scene, in instance
table order (id = instance token, category from the category name, x/y = ``translation[:2]``,
yaw = atan2(2(wz + xy), 1 - 2(y^2 + z^2)) of the (unit) [w, x, y, z] rotation, length = ``size[1]``,
width = ``size[0]``, valid where annotated, parked where the annotation has ``vehicle.parked``); plus,
when the version has sensor data, the ego (id ``"ego"``, CAR, :data:`EGO_LENGTH_M` x :data:`EGO_WIDTH_M`,
``is_ego``) from the key-frame LIDAR_TOP ego pose of each sample. The scene's lanes, stop lines and
traffic lights are those of its whole map.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from goalnet_data.errors import SourceFormatError
from goalnet_data.limits import DEFAULT_LIMITS, check_track_size
from goalnet_data.scene import AgentCategory, AgentTracks, Scene
from goalnet_data.scene.screen import quaternion_flags
from goalnet_data.sources.nuscenes.categories import category_from_nuscenes
from goalnet_data.sources.nuscenes.ego import EgoKeyframes, load_ego_keyframes
from goalnet_data.sources.nuscenes.jsonstream import DEFAULT_CHUNK_CHARS
from goalnet_data.sources.nuscenes.map_expansion import DEFAULT_RESOLUTION_M, MapData, load_map_cached, map_path
from goalnet_data.sources.nuscenes.predict_helper import iterate_annotations, xy_of
from goalnet_data.sources.nuscenes.splits import (
    load_prediction_scenes,
    prediction_split_scene_names,
    scene_names_of_split,
)
from goalnet_data.sources.nuscenes.tables import PARKED_ATTRIBUTE, AnnotationsUnavailableError, Tables, load_tables

logger = logging.getLogger(__name__)

EGO_ID = "ego"
"""Agent id of the recording vehicle."""

EGO_LENGTH_M = 4.08
"""Ego box length: the nuScenes Renault Zoe (4.084 m, rounded)."""

EGO_WIDTH_M = 1.73
"""Ego box width: the Renault Zoe without mirrors (1.730 m)."""


@dataclasses.dataclass(frozen=True)
class SceneInfo:
    """Summary of one scene.

    Attributes:
        token: scene token.
        name: scene name (``scene-0061``).
        description: scene description.
        map_name: the log's location (the map expansion name).
        log_token: log token.
        num_samples: number of keyframes (walked along ``next``).
        first_sample_token: first keyframe's token.
    """

    token: str
    name: str
    description: str
    map_name: str
    log_token: str
    num_samples: int
    first_sample_token: str


@dataclasses.dataclass(frozen=True)
class SceneTables:
    """The table rows of one scene, as plain arrays (cheap to send to a worker). T frames, A agents, M annotations.

    Attributes:
        dataroot: the dataroot (for the map).
        info: :class:`SceneInfo`.
        sample_tokens: (T,) sample tokens, frame order.
        timestamps_us: (T,) int64 sample timestamps.
        instance_tokens: (A,) instance tokens, instance-table order.
        category_names: (A,) category names.
        ann_frame: (M,) int32 frame of each annotation.
        ann_agent: (M,) int32 agent of each annotation.
        translation: (M, 3) float64.
        size: (M, 3) float64 [width, length, height].
        rotation: (M, 4) float64 [w, x, y, z].
        parked: (M,) bool, the annotation carries ``vehicle.parked``.
        ego_valid: (T,) bool, or None without sensor data.
        ego_translation: (T, 3) float64 (zeros where invalid).
        ego_rotation: (T, 4) float64.
    """

    dataroot: str
    info: SceneInfo
    sample_tokens: tuple[str, ...]
    timestamps_us: NDArray[np.int64]
    instance_tokens: tuple[str, ...]
    category_names: tuple[str, ...]
    ann_frame: NDArray[np.int32]
    ann_agent: NDArray[np.int32]
    translation: NDArray[np.float64]
    size: NDArray[np.float64]
    rotation: NDArray[np.float64]
    parked: NDArray[np.bool_]
    ego_valid: NDArray[np.bool_] | None
    ego_translation: NDArray[np.float64]
    ego_rotation: NDArray[np.float64]


@dataclasses.dataclass(frozen=True)
class NuScenesScene:
    """A :class:`Scene` with its nuScenes keys.

    Attributes:
        scene: the source-agnostic scene (``scene_id`` = scene token).
        info: :class:`SceneInfo` (token, name, map name, ...).
        sample_tokens: (T,) frame index -> sample token.
        has_ego: whether the last agent is the ego.
        bad_quaternion: (A,) bool, agents with a rotation that is not a unit quaternion (for
            :func:`goalnet_data.scene.screen.screen_tracks`); None: not checked.
    """

    scene: Scene
    info: SceneInfo
    sample_tokens: tuple[str, ...]
    has_ego: bool
    bad_quaternion: NDArray[np.bool_] | None = None

    def frame_of_sample(self, sample_token: str) -> int:
        """The frame index of a sample token.

        Raises:
            KeyError: the sample is not in this scene.
        """
        try:
            return self.sample_tokens.index(sample_token)
        except ValueError:
            raise KeyError(f"sample {sample_token!r} is not in scene {self.info.name}") from None


def yaw_from_quaternion(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Yaw (rad, CCW from +x) of [w, x, y, z] quaternions: the heading of the rotated +x axis.

    ``atan2(2(wz + xy), w^2 + x^2 - y^2 - z^2)``, which is ``atan2(2(wz + xy), 1 - 2(y^2 + z^2))`` for unit
    quaternions and, like the devkit's ``quaternion_yaw`` (which normalizes first), ignores the norm.

    Args:
        q: (..., 4) quaternions.

    Returns:
        (...,) yaw in [-pi, pi].
    """
    w, x, y, z = np.moveaxis(np.asarray(q, dtype=np.float64), -1, 0)
    out: NDArray[np.float64] = np.arctan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)
    return out


def build_scene(tables: SceneTables, map_data: MapData) -> NuScenesScene:
    """Build the :class:`NuScenesScene` of one scene from its tables and its map.

    Args:
        tables: from :meth:`NuScenesReader.scene_tables`.
        map_data: the scene's map (``load_map_cached(tables.dataroot, tables.info.map_name)``).

    Returns:
        :class:`NuScenesScene`.

    Raises:
        ValueError: ``map_data`` is not the scene's map.
    """
    if map_data.name != tables.info.map_name:
        raise ValueError(f"scene {tables.info.name} is on map {tables.info.map_name!r}, got {map_data.name!r}")
    t = len(tables.sample_tokens)
    a = len(tables.instance_tokens)
    has_ego = tables.ego_valid is not None
    n = a + int(has_ego)
    check_track_size(n, t, DEFAULT_LIMITS, str(Path(tables.dataroot)), f"scene {tables.info.name}")
    fields = {k: np.zeros((n, t), dtype=np.float64) for k in ("x", "y", "yaw", "length", "width")}
    valid = np.zeros((n, t), dtype=bool)
    parked = np.zeros((n, t), dtype=bool)
    f, g = tables.ann_frame, tables.ann_agent
    fields["x"][g, f] = tables.translation[:, 0]
    fields["y"][g, f] = tables.translation[:, 1]
    fields["yaw"][g, f] = yaw_from_quaternion(tables.rotation)
    fields["length"][g, f] = tables.size[:, 1]
    fields["width"][g, f] = tables.size[:, 0]
    valid[g, f] = True
    parked[g, f] = tables.parked
    category = [category_from_nuscenes(c).value for c in tables.category_names]
    ids = list(tables.instance_tokens)
    if tables.ego_valid is not None:
        ev = tables.ego_valid
        fields["x"][a] = tables.ego_translation[:, 0]
        fields["y"][a] = tables.ego_translation[:, 1]
        fields["yaw"][a] = yaw_from_quaternion(tables.ego_rotation)
        fields["length"][a] = EGO_LENGTH_M
        fields["width"][a] = EGO_WIDTH_M
        valid[a] = ev
        category.append(AgentCategory.CAR.value)
        ids.append(EGO_ID)
    tracks = AgentTracks(
        ids=np.array(ids, dtype=np.str_),
        category=np.array(category, dtype=np.int8),
        timestamps_us=tables.timestamps_us,
        valid=valid,
        parked=parked,
        is_ego=np.arange(n) >= a,
        **fields,
    )
    scene = Scene(
        scene_id=tables.info.token,
        map_name=map_data.name,
        tracks=tracks,
        lanes=map_data.lanes,
        stop_lines=map_data.stop_lines,
        traffic_lights=map_data.traffic_lights,
    )
    bad_q = quaternion_flags(tables.rotation, g, n)
    if tables.ego_valid is not None:
        ego_q = tables.ego_rotation[tables.ego_valid]
        bad_q[a] = quaternion_flags(ego_q, np.zeros(len(ego_q), np.int64), 1)[0]
    return NuScenesScene(
        scene=scene, info=tables.info, sample_tokens=tables.sample_tokens, has_ego=has_ego, bad_quaternion=bad_q
    )


class NuScenesReader:
    """Reads one version of a nuScenes dataroot.

    Attributes:
        dataroot: the dataroot.
        version: the tables folder (``v1.0-mini``, ``v1.0-trainval``, ``v1.0-test`` or any other name).
        tables: the loaded :class:`~goalnet_data.sources.nuscenes.tables.Tables`.
        centerline_resolution_m: resolution of the lane centerlines of :meth:`map`.
    """

    def __init__(
        self,
        dataroot: str | Path,
        version: str = "v1.0-mini",
        *,
        with_ego: bool = True,
        centerline_resolution_m: float = DEFAULT_RESOLUTION_M,
        skip_lanes_without_arclines: bool = False,
        chunk_chars: int = DEFAULT_CHUNK_CHARS,
    ) -> None:
        """Read and index the tables.

        Args:
            dataroot: the nuScenes dataroot.
            version: the version folder to read.
            with_ego: read the sensor tables for the ego track (when present).
            centerline_resolution_m: largest lane centerline spacing, metres.
            skip_lanes_without_arclines: see :func:`~.map_expansion.load_map` (default: such lanes raise).
            chunk_chars: JSON streaming chunk size.

        Raises:
            SourceFormatError: unknown version, missing tables, bad records.
        """
        self.dataroot = Path(dataroot)
        self.version = version
        self.centerline_resolution_m = float(centerline_resolution_m)
        self.skip_lanes_without_arclines = skip_lanes_without_arclines
        self.tables: Tables = load_tables(self.dataroot, version, chunk_chars)
        tb = self.tables
        self._ego: EgoKeyframes | None = load_ego_keyframes(tb, chunk_chars) if with_ego else None
        self._sample_index = {tok: i for i, tok in enumerate(tb.sample_tokens)}
        self._instance_index = {tok: i for i, tok in enumerate(tb.instance_tokens)}
        log_location = {lg.token: lg.location for lg in tb.logs}
        self._scene_samples: list[NDArray[np.int64]] = []
        self._infos: list[SceneInfo] = []
        for rec in tb.scenes:
            chain = self._walk(rec.token, rec.first_sample_token, rec.nbr_samples)
            self._scene_samples.append(chain)
            self._infos.append(
                SceneInfo(rec.token, rec.name, rec.description, log_location[rec.log_token], rec.log_token,
                          len(chain), rec.first_sample_token)
            )  # fmt: skip
        self._scene_index = {info.token: i for i, info in enumerate(self._infos)}
        self._name_index = {info.name: i for i, info in enumerate(self._infos)}
        ann = tb.annotations
        ann_scene = tb.sample_scene[ann.sample] if len(ann) else np.zeros(0, np.int32)
        self._ann_order = np.argsort(ann_scene, kind="stable")
        self._ann_offsets = np.searchsorted(ann_scene[self._ann_order], np.arange(len(tb.scenes) + 1))
        self._pair_keys, self._pair_ann = self._pair_index()
        parked = tb.attribute_names.index(PARKED_ATTRIBUTE) if PARKED_ATTRIBUTE in tb.attribute_names else -1
        self._parked_bit = np.uint64(1 << parked) if parked >= 0 else np.uint64(0)
        for name in sorted({info.map_name for info in self._infos}):
            map_path(self.dataroot, name)  # fail early on a log whose map is missing

    def _walk(self, scene_token: str, first: str, nbr_samples: int) -> NDArray[np.int64]:
        tb = self.tables
        scene_i = len(self._scene_samples)
        out: list[int] = []
        cur = self._sample_index[first]
        while cur >= 0:
            if int(tb.sample_scene[cur]) != scene_i:
                raise SourceFormatError(
                    str(tb.table_path("sample")), tb.sample_tokens[cur], "scene_token",
                    f"reached from scene {scene_token} along next but belongs to another scene",
                )  # fmt: skip
            if out and tb.sample_timestamp_us[cur] <= tb.sample_timestamp_us[out[-1]]:
                raise SourceFormatError(
                    str(tb.table_path("sample")), tb.sample_tokens[cur], "timestamp",
                    "not after the previous keyframe of the scene",
                )  # fmt: skip
            out.append(cur)
            if len(out) > len(tb.sample_tokens):
                raise SourceFormatError(str(tb.table_path("sample")), tb.sample_tokens[cur], "next", "cycle")
            cur = int(tb.sample_next[cur])
        if len(out) != nbr_samples:
            raise SourceFormatError(
                str(tb.table_path("scene")), scene_token, "nbr_samples",
                f"says {nbr_samples} but the next chain has {len(out)} samples",
            )  # fmt: skip
        return np.array(out, dtype=np.int64)

    def _pair_index(self) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        ann = self.tables.annotations
        keys = ann.sample.astype(np.int64) * (len(self.tables.instance_tokens) + 1) + ann.instance
        order = np.argsort(keys, kind="stable")
        return keys[order], order.astype(np.int64)

    @property
    def has_annotations(self) -> bool:
        """False for v1.0-test (an empty ``sample_annotation`` table)."""
        return len(self.tables.annotations) > 0

    def require_annotations(self) -> None:
        """Refuse label-related requests on a version without annotations.

        Raises:
            AnnotationsUnavailableError: the version has no annotations.
        """
        if not self.has_annotations:
            raise AnnotationsUnavailableError(self.tables.version_dir)

    @property
    def has_ego(self) -> bool:
        """Whether ego poses were read (sensor tables present and ``with_ego``)."""
        return self._ego is not None

    def map_names(self) -> tuple[str, ...]:
        """Maps the version's scenes use, sorted."""
        return tuple(sorted({info.map_name for info in self._infos}))

    def scenes(self, split: str | None = None) -> list[SceneInfo]:
        """Scenes of the version, in scene-table order, optionally only those of a plain split.

        Args:
            split: None for all, or one of :data:`~goalnet_data.sources.nuscenes.splits.SCENE_SPLITS`.

        Raises:
            ValueError: unknown split.
        """
        if split is None:
            return list(self._infos)
        names = set(scene_names_of_split(split))
        out = [info for info in self._infos if info.name in names]
        if not out:
            logger.warning("%s: split %r has no scenes in %s", self.dataroot, split, self.version)
        return out

    def scene_info(self, scene: str) -> SceneInfo:
        """The :class:`SceneInfo` of a scene token or name.

        Raises:
            KeyError: no such scene.
        """
        i = self._scene_index.get(scene, self._name_index.get(scene))
        if i is None:
            raise KeyError(f"no scene {scene!r} in {self.tables.version_dir}")
        return self._infos[i]

    def prediction_tokens(self, split: str, *, present_only: bool = True) -> dict[str, list[tuple[str, str]]]:
        """The prediction challenge split: scene name -> [(instance_token, sample_token)], devkit order.

        Flattening the values in order gives ``get_prediction_challenge_split(split)``. With
        ``present_only`` (the default), scenes this version does not contain are left out (e.g. ``train``
        on v1.0-mini gives the mini scenes that are in train) and every listed token is checked.

        Raises:
            ValueError: unknown split.
            AnnotationsUnavailableError: the version has no annotations.
            SourceFormatError: a bad split file, or a listed token that this version lacks.
        """
        names = prediction_split_scene_names(split)
        self.require_annotations()
        data = load_prediction_scenes(self.dataroot)
        out: dict[str, list[tuple[str, str]]] = {}
        for name in names:
            if name not in data or (present_only and name not in self._name_index):
                continue
            pairs = data[name]
            if present_only:
                self._check_pairs(name, pairs)
            out[name] = pairs
        return out

    def _check_pairs(self, name: str, pairs: list[tuple[str, str]]) -> None:
        path = str(self.dataroot / "maps" / "prediction" / "prediction_scenes.json")
        scene_i = self._name_index[name]
        for k, (inst, sample) in enumerate(pairs):
            s_i = self._sample_index.get(sample)
            if s_i is None or int(self.tables.sample_scene[s_i]) != scene_i:
                raise SourceFormatError(path, name, f"entry {k}", f"sample {sample!r} is not a sample of {name}")
            if self._annotation(inst, sample) < 0:
                raise SourceFormatError(path, name, f"entry {k}", f"instance {inst!r} is not annotated in {sample!r}")

    def _annotation(self, instance_token: str, sample_token: str) -> int:
        s_i = self._sample_index.get(sample_token)
        n_i = self._instance_index.get(instance_token)
        if s_i is None or n_i is None:
            return -1
        key = s_i * (len(self.tables.instance_tokens) + 1) + n_i
        k = int(np.searchsorted(self._pair_keys, key))
        if k < len(self._pair_keys) and self._pair_keys[k] == key:
            return int(self._pair_ann[k])
        return -1

    def annotation_index(self, instance_token: str, sample_token: str) -> int:
        """Index into ``tables.annotations`` of the annotation of an instance at a sample.

        Raises:
            AnnotationsUnavailableError: the version has no annotations.
            KeyError: no such annotation.
        """
        self.require_annotations()
        k = self._annotation(instance_token, sample_token)
        if k < 0:
            raise KeyError(f"instance {instance_token!r} has no annotation at sample {sample_token!r}")
        return k

    def past_for_agent(self, instance_token: str, sample_token: str, seconds: float) -> NDArray[np.float64]:
        """``PredictHelper.get_past_for_agent(..., in_agent_frame=False)``: (n, 2) global xy, newest first.

        See :mod:`~goalnet_data.sources.nuscenes.predict_helper`; (0, 2) when there is no past.

        Raises:
            AnnotationsUnavailableError: the version has no annotations.
            KeyError: no such annotation.
            ValueError: negative ``seconds``.
        """
        start = self.annotation_index(instance_token, sample_token)
        ann = self.tables.annotations
        return xy_of(ann, iterate_annotations(ann, self.tables.sample_timestamp_us, start, seconds, "prev"))

    def future_for_agent(self, instance_token: str, sample_token: str, seconds: float) -> NDArray[np.float64]:
        """``PredictHelper.get_future_for_agent(..., in_agent_frame=False)``: (n, 2) global xy, oldest first.

        Raises:
            AnnotationsUnavailableError: the version has no annotations.
            KeyError: no such annotation.
            ValueError: negative ``seconds``.
        """
        start = self.annotation_index(instance_token, sample_token)
        ann = self.tables.annotations
        return xy_of(ann, iterate_annotations(ann, self.tables.sample_timestamp_us, start, seconds, "next"))

    def scene_tables(self, scene_token: str) -> SceneTables:
        """The rows of one scene as :class:`SceneTables` (see the module docstring for worker use).

        Raises:
            KeyError: no such scene.
        """
        if scene_token not in self._scene_index:
            raise KeyError(f"no scene {scene_token!r} in {self.tables.version_dir}")
        i = self._scene_index[scene_token]
        tb = self.tables
        ann = tb.annotations
        samples = self._scene_samples[i]
        frame_of = {int(s): k for k, s in enumerate(samples)}
        idx = self._ann_order[self._ann_offsets[i] : self._ann_offsets[i + 1]]
        idx = idx[np.isin(ann.sample[idx], samples)]  # drop annotations on samples off the next chain
        inst = ann.instance[idx]
        agents, agent_of = np.unique(inst, return_inverse=True)
        ego_valid = None
        ego_t = np.zeros((len(samples), 3))
        ego_r = np.zeros((len(samples), 4))
        if self._ego is not None:
            ego_valid = self._ego.valid[samples]
            ego_t = self._ego.translation[samples]
            ego_r = self._ego.rotation[samples]
        return SceneTables(
            dataroot=str(self.dataroot),
            info=self._infos[i],
            sample_tokens=tuple(tb.sample_tokens[s] for s in samples),
            timestamps_us=tb.sample_timestamp_us[samples],
            instance_tokens=tuple(tb.instance_tokens[k] for k in agents),
            category_names=tuple(tb.category_names[tb.instance_category[k]] for k in agents),
            ann_frame=np.array([frame_of[int(s)] for s in ann.sample[idx]], dtype=np.int32).reshape(-1),
            ann_agent=agent_of.astype(np.int32).reshape(-1),
            translation=ann.translation[idx],
            size=ann.size[idx],
            rotation=ann.rotation[idx],
            parked=(ann.attributes[idx] & self._parked_bit) != 0,
            ego_valid=ego_valid,
            ego_translation=ego_t,
            ego_rotation=ego_r,
        )

    def map(self, map_name: str) -> MapData:
        """The map ``map_name``, parsed once per process (see :func:`load_map_cached`).

        Raises:
            SourceFormatError: unknown map or bad map content.
        """
        return load_map_cached(
            self.dataroot,
            map_name,
            self.centerline_resolution_m,
            skip_lanes_without_arclines=self.skip_lanes_without_arclines,
        )

    def load_scene(self, scene_token: str) -> NuScenesScene:
        """Build one scene (its tables plus its map).

        Raises:
            KeyError: no such scene.
            SourceFormatError: bad map content.
        """
        tables = self.scene_tables(scene_token)
        return build_scene(tables, self.map(tables.info.map_name))
