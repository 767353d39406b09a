"""The nuScenes v1.0 tables needed for prediction, read without nuscenes-devkit into compact arrays.

Read tables (``<dataroot>/<version>/<table>.json``): scene, sample, sample_annotation, instance,
category, attribute, log and map are required; sample_data, calibrated_sensor, sensor and ego_pose are
optional (generated data may leave them out or empty, and then there is no ego track). visibility is
not read. Every table is streamed with :func:`~goalnet_data.sources.nuscenes.jsonstream.iter_json_list`;
annotations are kept struct-of-arrays (tokens as fixed-width bytes, foreign keys as int32 indices,
geometry as float64), about 150 bytes per annotation instead of ~1 kB of JSON text.

Checks (each a :class:`~goalnet_data.errors.SourceFormatError` naming file, record token and field):
missing files, malformed JSON, missing or mistyped fields, NaN/inf numbers, dangling tokens
(``sample.scene_token``, ``sample_annotation.{sample,instance,attribute}_token(s)``, ``prev``/``next``,
``instance.category_token``, ``scene.log_token`` / ``first_sample_token``), duplicate tokens and
duplicate (sample, instance) annotations.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from goalnet_data.errors import GoalnetError, SourceFormatError
from goalnet_data.sources.nuscenes.annotations import AnnotationTable, load_annotations
from goalnet_data.sources.nuscenes.jsonstream import DEFAULT_CHUNK_CHARS, iter_json_list
from goalnet_data.sources.nuscenes.records import RecordReader, resolve_ref
from goalnet_data.sources.nuscenes.versions import OFFICIAL_VERSIONS, version_dir

logger = logging.getLogger(__name__)

VERSIONS = OFFICIAL_VERSIONS
"""The nuScenes release names; any tables folder is accepted (:mod:`.versions`)."""

REQUIRED_TABLES = ("scene", "sample", "sample_annotation", "instance", "category", "attribute", "log", "map")
"""Tables that must exist (``sample_annotation`` may be ``[]``, as in v1.0-test)."""

PARKED_ATTRIBUTE = "vehicle.parked"
_MAX_ATTRIBUTES = 64


@dataclasses.dataclass(frozen=True)
class SceneRecord:
    """One ``scene`` record.

    Attributes:
        token: scene token.
        name: scene name (``scene-0061``).
        description: free text.
        log_token: the log's token.
        nbr_samples: number of keyframes the table claims.
        first_sample_token: first keyframe.
    """

    token: str
    name: str
    description: str
    log_token: str
    nbr_samples: int
    first_sample_token: str


@dataclasses.dataclass(frozen=True)
class LogRecord:
    """One ``log`` record: ``location`` is the map name."""

    token: str
    logfile: str
    location: str


@dataclasses.dataclass(frozen=True)
class Tables:
    """The prediction tables of one version. S samples, I instances.

    Attributes:
        version_dir: ``<dataroot>/<version>``.
        scenes: scene records in table order.
        logs: log records in table order.
        sample_tokens: (S,) sample tokens in table order.
        sample_timestamp_us: (S,) int64.
        sample_scene: (S,) int32 scene index.
        instance_tokens: (I,) instance tokens.
        instance_category: (I,) int32 category index.
        category_names: category names in table order.
        attribute_names: attribute names in table order.
        annotations: :class:`AnnotationTable`.
    """

    version_dir: Path
    scenes: tuple[SceneRecord, ...]
    logs: tuple[LogRecord, ...]
    sample_tokens: tuple[str, ...]
    sample_timestamp_us: NDArray[np.int64]
    sample_scene: NDArray[np.int32]
    sample_next: NDArray[np.int32]
    instance_tokens: tuple[str, ...]
    instance_category: NDArray[np.int32]
    category_names: tuple[str, ...]
    attribute_names: tuple[str, ...]
    annotations: AnnotationTable

    def table_path(self, table: str) -> Path:
        """``<version_dir>/<table>.json``."""
        return self.version_dir / f"{table}.json"


def table_file(vdir: Path, table: str) -> Path:
    """The path of a required table, which must exist."""
    path = vdir / f"{table}.json"
    if not path.is_file():
        raise SourceFormatError(str(path), "-", "-", f"missing table {table!r}")
    return path


def _records(path: Path, chunk_chars: int) -> Iterator[tuple[int, dict[str, Any], RecordReader]]:
    rd = RecordReader(path)
    for i, rec in enumerate(iter_json_list(path, chunk_chars)):
        yield i, rd.obj(rec, i), rd


def _index(tokens: Sequence[str], path: Path) -> dict[str, int]:
    out: dict[str, int] = {}
    for i, tok in enumerate(tokens):
        if tok in out:
            raise SourceFormatError(str(path), tok, "token", f"duplicate token (records #{out[tok]} and #{i})")
        out[tok] = i
    return out


def load_tables(dataroot: str | Path, version: str, chunk_chars: int = DEFAULT_CHUNK_CHARS) -> Tables:
    """Read the prediction tables of ``version`` under ``dataroot``.

    Args:
        dataroot: the nuScenes dataroot.
        version: the tables folder name (any name, see :mod:`.versions`).
        chunk_chars: streaming chunk size (see :mod:`~goalnet_data.sources.nuscenes.jsonstream`).

    Returns:
        :class:`Tables`.

    Raises:
        SourceFormatError: see the module docstring.
    """
    vdir = version_dir(dataroot, version)
    paths = {t: table_file(vdir, t) for t in REQUIRED_TABLES}

    categories = [
        (rd.str_(r, i, "token", allow_empty=False), rd.str_(r, i, "name"))
        for i, r, rd in _records(paths["category"], chunk_chars)
    ]
    category_index = _index([c[0] for c in categories], paths["category"])
    attributes = [
        (rd.str_(r, i, "token", allow_empty=False), rd.str_(r, i, "name"))
        for i, r, rd in _records(paths["attribute"], chunk_chars)
    ]
    if len(attributes) > _MAX_ATTRIBUTES:
        raise SourceFormatError(str(paths["attribute"]), "-", "-", f"more than {_MAX_ATTRIBUTES} attributes")
    attribute_index = _index([a[0] for a in attributes], paths["attribute"])

    logs = tuple(
        LogRecord(
            rd.str_(r, i, "token", allow_empty=False),
            rd.str_(r, i, "logfile"),
            rd.str_(r, i, "location", allow_empty=False),
        )
        for i, r, rd in _records(paths["log"], chunk_chars)
    )
    log_index = _index([lg.token for lg in logs], paths["log"])
    for i, r, rd in _records(paths["map"], chunk_chars):
        for tok in rd.str_list(r, i, "log_tokens"):
            if tok not in log_index:
                raise rd.error(r, i, "log_tokens", f"dangling token {tok!r}: no such log")

    scene_rows: list[tuple[int, dict[str, Any], RecordReader]] = list(_records(paths["scene"], chunk_chars))
    scene_index = _index([rd.str_(r, i, "token", allow_empty=False) for i, r, rd in scene_rows], paths["scene"])

    sample_tok: list[str] = []
    sample_ts: list[int] = []
    sample_scene: list[int] = []
    sample_next_tok: list[tuple[str, int, dict[str, Any], RecordReader]] = []
    for i, r, rd in _records(paths["sample"], chunk_chars):
        sample_tok.append(rd.str_(r, i, "token", allow_empty=False))
        sample_ts.append(rd.timestamp_us(r, i, "timestamp"))
        sample_scene.append(resolve_ref(scene_index, rd, r, i, "scene_token", "scene"))
        sample_next_tok.append((rd.str_(r, i, "next"), i, r, rd))
    sample_index = _index(sample_tok, paths["sample"])
    sample_next = np.array(
        [-1 if not tok else resolve_ref(sample_index, rd, r, i, "next", "sample") for tok, i, r, rd in sample_next_tok],
        dtype=np.int32,
    )
    del sample_next_tok

    scenes: list[SceneRecord] = []
    for i, r, rd in scene_rows:
        log_i = resolve_ref(log_index, rd, r, i, "log_token", "log")
        first = rd.str_(r, i, "first_sample_token", allow_empty=False)
        if first not in sample_index:
            raise rd.error(r, i, "first_sample_token", f"dangling token {first!r}: no such sample")
        scenes.append(
            SceneRecord(
                token=rd.str_(r, i, "token"),
                name=rd.str_(r, i, "name", allow_empty=False),
                description=str(r.get("description", "")),
                log_token=logs[log_i].token,
                nbr_samples=rd.int_(r, i, "nbr_samples"),
                first_sample_token=first,
            )
        )

    instance_tok: list[str] = []
    instance_cat: list[int] = []
    for i, r, rd in _records(paths["instance"], chunk_chars):
        instance_tok.append(rd.str_(r, i, "token", allow_empty=False))
        instance_cat.append(resolve_ref(category_index, rd, r, i, "category_token", "category"))
    instance_index = _index(instance_tok, paths["instance"])

    annotations = load_annotations(
        paths["sample_annotation"], chunk_chars, sample_index, instance_index, attribute_index
    )
    logger.info(
        "%s: %d scenes, %d samples, %d instances, %d annotations",
        vdir,
        len(scenes),
        len(sample_tok),
        len(instance_tok),
        len(annotations),
    )
    return Tables(
        version_dir=vdir,
        scenes=tuple(scenes),
        logs=logs,
        sample_tokens=tuple(sample_tok),
        sample_timestamp_us=np.array(sample_ts, dtype=np.int64),
        sample_scene=np.array(sample_scene, dtype=np.int32),
        sample_next=sample_next,
        instance_tokens=tuple(instance_tok),
        instance_category=np.array(instance_cat, dtype=np.int32),
        category_names=tuple(c[1] for c in categories),
        attribute_names=tuple(a[1] for a in attributes),
        annotations=annotations,
    )


class AnnotationsUnavailableError(GoalnetError):
    """The version has no annotations (v1.0-test): labels, pasts and futures cannot be produced."""

    def __init__(self, version_dir: Path) -> None:
        """Name the version folder whose ``sample_annotation.json`` is empty."""
        self.version_dir = version_dir
        super().__init__(
            f"{version_dir / 'sample_annotation.json'}: record -: field -: no annotations in this version "
            "(v1.0-test has none); agent pasts, futures and labels are unavailable"
        )
