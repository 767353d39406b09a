"""nuScenes source: v1.0 tables + map expansion v1.3 -> :class:`goalnet_data.scene.Scene`, without nuscenes-devkit.

Modules: :mod:`.jsonstream` (bounded-memory JSON list streaming), :mod:`.tables` (the prediction tables as
compact arrays), :mod:`.ego` (ego poses at keyframes), :mod:`.splits` (scene and prediction splits),
:mod:`.arcline` (the devkit's arcline math), :mod:`.map_expansion` (lanes, connectivity, stop lines,
traffic lights), :mod:`.predict_helper` (PredictHelper past/future semantics), :mod:`.reader` (the API).
"""

from goalnet_data.sources.nuscenes.arcline import ArclinePath, discretize, discretize_lane, pose_at, sample_lane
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
