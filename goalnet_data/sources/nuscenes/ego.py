"""The ego vehicle at keyframes: ``sample -> sample_data (LIDAR_TOP, key frame) -> ego_pose``.

The sensor tables are optional: when ``sample_data.json`` is missing or ``[]`` (generated data, the
reconstructed v1.0-mini), there is no ego track. When it has records, ``sensor``, ``calibrated_sensor``
and ``ego_pose`` are required. Only the key-frame LIDAR_TOP rows of ``sample_data`` and the ego poses
they name are kept, so the 2.6 M-row trainval tables stream in bounded memory.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from goalnet_data.errors import SourceFormatError
from goalnet_data.sources.nuscenes.jsonstream import DEFAULT_CHUNK_CHARS, iter_json_list
from goalnet_data.sources.nuscenes.records import RecordReader
from goalnet_data.sources.nuscenes.tables import Tables, table_file

logger = logging.getLogger(__name__)

EGO_CHANNEL = "LIDAR_TOP"
"""The sensor channel whose key-frame ``sample_data`` gives the ego pose of a sample."""


@dataclasses.dataclass(frozen=True)
class EgoKeyframes:
    """Ego pose at every sample (keyframe), indexed like the sample table. S samples.

    Attributes:
        valid: (S,) bool, the sample has a key-frame LIDAR_TOP ego pose.
        translation: (S, 3) float64 global position (z is 0 in nuScenes).
        rotation: (S, 4) float64 quaternion [w, x, y, z].
    """

    valid: NDArray[np.bool_]
    translation: NDArray[np.float64]
    rotation: NDArray[np.float64]


def _has_records(path: Path, chunk_chars: int) -> bool:
    if not path.is_file():
        return False
    for _ in iter_json_list(path, chunk_chars):
        return True
    return False


def load_ego_keyframes(tables: Tables, chunk_chars: int = DEFAULT_CHUNK_CHARS) -> EgoKeyframes | None:
    """Ego poses at keyframes, or None when the version has no sensor data.

    Args:
        tables: the loaded prediction tables (for the sample index).
        chunk_chars: streaming chunk size.

    Returns:
        :class:`EgoKeyframes`, or None when ``sample_data.json`` is missing or empty.

    Raises:
        SourceFormatError: a sensor table is missing or malformed, or a token dangles.
    """
    vdir = tables.version_dir
    sd_path = vdir / "sample_data.json"
    if not _has_records(sd_path, chunk_chars):
        logger.info("%s: no sample_data records, so no ego track", vdir)
        return None
    sensor_path = table_file(vdir, "sensor")
    rd = RecordReader(sensor_path)
    lidar_sensors = set()
    for i, rec in enumerate(iter_json_list(sensor_path, chunk_chars)):
        r = rd.obj(rec, i)
        if rd.str_(r, i, "channel") == EGO_CHANNEL:
            lidar_sensors.add(rd.str_(r, i, "token"))
    calib_path = table_file(vdir, "calibrated_sensor")
    rd = RecordReader(calib_path)
    lidar_calibs = set()
    for i, rec in enumerate(iter_json_list(calib_path, chunk_chars)):
        r = rd.obj(rec, i)
        if rd.str_(r, i, "sensor_token") in lidar_sensors:
            lidar_calibs.add(rd.str_(r, i, "token"))
    sample_index = {tok: i for i, tok in enumerate(tables.sample_tokens)}
    wanted: dict[str, tuple[int, str]] = {}  # ego_pose token -> (sample index, sample_data token)
    rd = RecordReader(sd_path)
    for i, rec in enumerate(iter_json_list(sd_path, chunk_chars)):
        r = rd.obj(rec, i)
        if not (rd.bool_(r, i, "is_key_frame") and rd.str_(r, i, "calibrated_sensor_token") in lidar_calibs):
            continue
        sample_tok = rd.str_(r, i, "sample_token")
        s_i = sample_index.get(sample_tok)
        if s_i is None:
            raise rd.error(r, i, "sample_token", f"dangling token {sample_tok!r}: no such sample")
        wanted[rd.str_(r, i, "ego_pose_token", allow_empty=False)] = (s_i, rd.str_(r, i, "token"))
    n = len(tables.sample_tokens)
    valid = np.zeros(n, dtype=bool)
    translation = np.zeros((n, 3), dtype=np.float64)
    rotation = np.zeros((n, 4), dtype=np.float64)
    rotation[:, 0] = 1.0
    pose_path = table_file(vdir, "ego_pose")
    rd = RecordReader(pose_path)
    for i, rec in enumerate(iter_json_list(pose_path, chunk_chars)):
        r = rd.obj(rec, i)
        hit = wanted.pop(rd.str_(r, i, "token"), None)
        if hit is None:
            continue
        s_i = hit[0]
        translation[s_i] = rd.floats(r, i, "translation", 3)
        rotation[s_i] = rd.floats(r, i, "rotation", 4)
        valid[s_i] = True
    if wanted:
        tok, (_, sd_token) = next(iter(wanted.items()))
        raise SourceFormatError(str(sd_path), sd_token, "ego_pose_token", f"dangling token {tok!r}: no such ego_pose")
    logger.info("%s: ego pose at %d of %d samples", vdir, int(valid.sum()), n)
    return EgoKeyframes(valid=valid, translation=translation, rotation=rotation)
