"""nuScenes source: v1.0 tables + map expansion v1.3 -> :class:`goalnet_data.scene.Scene`, without nuscenes-devkit.

Supported:

- versions: any tables folder of the dataroot (``v1.0-mini``, ``v1.0-trainval``, ``v1.0-test``, ``v1.01-train``,
  ...; :mod:`.versions`); without annotations (v1.0-test) ``has_annotations`` is False and pasts, futures and
  prediction tokens raise :class:`AnnotationsUnavailableError`.
- tables: scene, sample, sample_annotation, instance, category, attribute, log, map (required); sample_data,
  calibrated_sensor, sensor, ego_pose (optional: without sample_data records there is no ego track).
  ``sample_annotation`` is streamed (:mod:`.jsonstream`): 399 MiB peak for a 992 MB file of 1.6 M records.
- splits: plain scene splits ``train``, ``val``, ``test``, ``mini_train``, ``mini_val``, ``train_detect``,
  ``train_track`` (the devkit's lists, ``scene_splits.json``), and the prediction challenge splits
  ``mini_train``, ``mini_val``, ``train``, ``train_val``, ``val`` exactly as ``get_prediction_challenge_split``.
- maps: any ``maps/expansion/<name>.json`` of version >= 1.3: lanes and lane connectors from ``arcline_path_3``
  with the devkit's arithmetic (:mod:`goalnet_data.geometry.arcline`, bit-equal ``discretize_lanes``),
  successors, lane types, intersections, stop lines by type, traffic lights (no states).
- PredictHelper's ``get_past_for_agent`` / ``get_future_for_agent`` (``in_agent_frame=False``), exactly.

Bad input raises :class:`~goalnet_data.errors.SourceFormatError` naming file, record (token) and field.

Modules: :mod:`.jsonstream` (bounded-memory JSON list streaming), :mod:`.tables` (the prediction tables as
compact arrays), :mod:`.ego` (ego poses at keyframes), :mod:`.splits` (scene and prediction splits),
:mod:`goalnet_data.geometry.arcline` (the devkit's arcline math), :mod:`.map_expansion` (lanes,
connectivity, stop lines, traffic lights), :mod:`.predict_helper` (PredictHelper past/future semantics),
:mod:`.reader` (the API).
"""

from goalnet_data.geometry.arcline import ArclinePath, discretize, discretize_lane, pose_at, sample_lane
from goalnet_data.sources.nuscenes.map_expansion import MapData, available_maps, load_map, load_map_cached
from goalnet_data.sources.nuscenes.reader import (
    EGO_ID,
    NuScenesReader,
    NuScenesScene,
    SceneInfo,
    SceneTables,
    build_scene,
    yaw_from_quaternion,
)
from goalnet_data.sources.nuscenes.splits import PREDICTION_SPLITS, SCENE_SPLITS
from goalnet_data.sources.nuscenes.tables import VERSIONS, AnnotationsUnavailableError

__all__ = [
    "EGO_ID",
    "PREDICTION_SPLITS",
    "SCENE_SPLITS",
    "VERSIONS",
    "AnnotationsUnavailableError",
    "ArclinePath",
    "MapData",
    "NuScenesReader",
    "NuScenesScene",
    "SceneInfo",
    "SceneTables",
    "available_maps",
    "build_scene",
    "discretize",
    "discretize_lane",
    "load_map",
    "load_map_cached",
    "pose_at",
    "sample_lane",
    "yaw_from_quaternion",
]
