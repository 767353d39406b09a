"""``sample_annotation.json`` streamed into struct-of-arrays (:class:`AnnotationTable`) in bounded memory.

Each record is decoded by :func:`~goalnet_data.sources.nuscenes.jsonstream.iter_json_list`, its needed fields
are appended to small per-batch Python lists, and every :data:`_BATCH` records the batch is packed into
growable numpy columns (:class:`_Column`). Tokens are fixed-width bytes; ``sample_token`` and
``instance_token`` become int32 indices at once; ``prev`` / ``next`` are kept as 64-bit string hashes and
resolved to indices at the end (an exact second pass runs in the unlikely case of a hash collision).
Kept: about 144 bytes per annotation; measured peak 398 MiB for a 992 MB file of 1.6 M annotations
(json.load: 3.5 GiB).
"""

from __future__ import annotations

import array
import dataclasses
import logging
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from goalnet_data.errors import SourceFormatError
from goalnet_data.sources.nuscenes.jsonstream import iter_json_list
from goalnet_data.sources.nuscenes.records import RecordReader, resolve_ref

logger = logging.getLogger(__name__)

_BATCH = 8192
"""Annotations held as Python objects before they are packed into arrays (about 4 MB)."""


_NUMBERS = frozenset((float, int))
"""The JSON value types a coordinate may have (``type(v) in _NUMBERS``: a bool is not a number here)."""


@dataclasses.dataclass(frozen=True)
class AnnotationTable:
    """All ``sample_annotation`` records, struct-of-arrays, in file order. M annotations.

    Attributes:
        token: (M,) bytes annotation tokens.
        sample: (M,) int32 index into the sample table.
        instance: (M,) int32 index into the instance table.
        translation: (M, 3) float64 global box centre.
        size: (M, 3) float64 [width, length, height].
        rotation: (M, 4) float64 quaternion [w, x, y, z].
        attributes: (M,) uint64 bit mask over the attribute table (bit i = attribute i).
        prev: (M,) int32 index of the previous annotation of the instance, -1 for none.
        next: (M,) int32 index of the next annotation, -1 for none.
    """

    token: NDArray[np.bytes_]
    sample: NDArray[np.int32]
    instance: NDArray[np.int32]
    translation: NDArray[np.float64]
    size: NDArray[np.float64]
    rotation: NDArray[np.float64]
    attributes: NDArray[np.uint64]
    prev: NDArray[np.int32]
    next: NDArray[np.int32]

    def __len__(self) -> int:
        """M."""
        return len(self.token)


class _Column:
    """A growable array written batch by batch.

    The capacity starts at a size hint (over-estimating is free: numpy's large ``np.empty`` pages are only
    resident once written) and doubles when exceeded. No per-batch arrays are kept, because freed small
    arrays are not returned to the operating system and would double the peak resident size.
    """

    def __init__(self, dtype: Any, capacity: int, width: int = 0) -> None:
        self.data: NDArray[Any] = np.empty((capacity, width) if width else capacity, dtype=dtype)
        self.n = 0

    def extend(self, values: NDArray[Any]) -> None:
        need = self.n + len(values)
        data = self.data
        if data.dtype.kind == "S" and values.dtype.itemsize > data.dtype.itemsize:
            data = data.astype(values.dtype)  # a token longer than any before: widen (hand-made data only)
        if need > len(data):
            grown = np.empty((max(need, 2 * len(data)), *data.shape[1:]), dtype=data.dtype)
            grown[: self.n] = data[: self.n]
            data = grown
        data[self.n : need] = values
        self.data = data
        self.n = need

    def view(self) -> NDArray[Any]:
        return self.data[: self.n]


class _AnnotationBatches:
    """Accumulates annotation fields in batches of plain lists, packed into growable columns.

    ``prev`` / ``next`` are kept as 64-bit string hashes (``links="hash"``, 16 bytes per annotation) or as
    the token bytes (``links="exact"``, 64 bytes); see :func:`_load_annotations`.
    """

    def __init__(self, links: str, capacity: int) -> None:
        self.links = links
        self.cols: dict[str, list[Any]] = {k: [] for k in ("token", "sample", "instance", "attr", "prev", "next")}
        self.geom = array.array("d")
        link_dtype = np.int64 if links == "hash" else "S32"
        self.done: dict[str, _Column] = {
            "token": _Column("S32", capacity),
            "prev": _Column(link_dtype, capacity),
            "next": _Column(link_dtype, capacity),
            "sample": _Column(np.int32, capacity),
            "instance": _Column(np.int32, capacity),
            "attr": _Column(np.uint64, capacity),
            "geom": _Column(np.float64, capacity, width=10),
        }

    def flush(self) -> None:
        c = self.cols
        if not c["token"]:
            return
        link_dtype = np.int64 if self.links == "hash" else np.bytes_
        self.done["token"].extend(np.array(c["token"], dtype=np.bytes_))
        self.done["prev"].extend(np.array(c["prev"], dtype=link_dtype))
        self.done["next"].extend(np.array(c["next"], dtype=link_dtype))
        self.done["sample"].extend(np.array(c["sample"], dtype=np.int32))
        self.done["instance"].extend(np.array(c["instance"], dtype=np.int32))
        self.done["attr"].extend(np.array(c["attr"], dtype=np.uint64))
        self.done["geom"].extend(np.frombuffer(self.geom, dtype=np.float64).reshape(-1, 10))
        self.geom = array.array("d")
        for v in c.values():
            v.clear()

    def concat(self, key: str, empty: NDArray[Any]) -> NDArray[Any]:
        """The filled part of a column (``empty`` when there are no rows)."""
        col = self.done.pop(key)
        return col.view() if col.n else empty


def _token_hashes(tokens: NDArray[np.bytes_]) -> NDArray[np.int64]:
    """Python string hashes of the tokens (as ``hash(token)`` gave while parsing), in blocks."""
    out = np.empty(len(tokens), dtype=np.int64)
    block = 1 << 16
    for lo in range(0, len(tokens), block):
        out[lo : lo + block] = [hash(t.decode()) for t in tokens[lo : lo + block]]
    return out


class _HashCollision(Exception):
    """Two different annotation tokens share a 64-bit hash: redo the links with exact tokens."""


def load_annotations(
    path: Path,
    chunk_chars: int,
    sample_index: dict[str, int],
    instance_index: dict[str, int],
    attribute_index: dict[str, int],
) -> AnnotationTable:
    """Stream ``sample_annotation.json`` into an :class:`AnnotationTable`.

    ``prev`` / ``next`` tokens are first resolved through 64-bit hashes of the token strings, which keeps
    them at 16 bytes per annotation; if two distinct annotation tokens share a hash (or hash to the
    "none" value 0), the file is read a second time with exact token bytes. Peak memory is about
    150-250 bytes per annotation (a fifth to a quarter of the JSON text).
    """
    try:
        return _load_annotations_pass(path, chunk_chars, sample_index, instance_index, attribute_index, "hash")
    except _HashCollision:
        logger.warning("%s: token hash collision; re-reading with exact prev/next tokens", path)
        return _load_annotations_pass(path, chunk_chars, sample_index, instance_index, attribute_index, "exact")


def _load_annotations_pass(
    path: Path,
    chunk_chars: int,
    sample_index: dict[str, int],
    instance_index: dict[str, int],
    attribute_index: dict[str, int],
    links: str,
) -> AnnotationTable:
    acc = _AnnotationBatches(links, capacity=path.stat().st_size // 250 + 1024)
    c = acc.cols
    by_hash = links == "hash"
    rd = RecordReader(path)
    for i, rec in enumerate(iter_json_list(path, chunk_chars)):
        try:  # fast path; any surprise is diagnosed field by field below
            tok = rec["token"]
            s_i = sample_index[rec["sample_token"]]
            n_i = instance_index[rec["instance_token"]]
            tr, sz, rot = rec["translation"], rec["size"], rec["rotation"]
            if len(tr) != 3 or len(sz) != 3 or len(rot) != 4:
                raise TypeError
            geom = [*tr, *sz, *rot]
            mask = 0
            for a in rec["attribute_tokens"]:
                mask |= 1 << attribute_index[a]
            prev, nxt = rec["prev"], rec["next"]
            if (
                not isinstance(tok, str)
                or not tok
                or not isinstance(prev, str)
                or not isinstance(nxt, str)
                or not _NUMBERS.issuperset(map(type, geom))  # not bool (array("d") would take it), str, None
            ):
                raise TypeError
        except (KeyError, TypeError, ValueError):
            _diagnose_annotation(rd, rec, i, sample_index, instance_index, attribute_index)
            raise rd.error(rec, i, "-", "unreadable annotation") from None
        c["token"].append(tok.encode())
        c["sample"].append(s_i)
        c["instance"].append(n_i)
        acc.geom.extend(geom)
        c["attr"].append(mask)
        if by_hash:
            c["prev"].append(hash(prev) if prev else 0)
            c["next"].append(hash(nxt) if nxt else 0)
        else:
            c["prev"].append(prev.encode())
            c["next"].append(nxt.encode())
        if len(c["token"]) >= _BATCH:
            acc.flush()
    acc.flush()
    tokens = acc.concat("token", np.zeros(0, dtype="S1"))
    geom_all = acc.concat("geom", np.zeros((0, 10)))
    bad = ~np.isfinite(geom_all)
    if bad.any():
        row, col = (int(v) for v in np.argwhere(bad)[0])
        field = ("translation", "size", "rotation")[0 if col < 3 else (1 if col < 6 else 2)]
        raise SourceFormatError(str(path), tokens[row].decode(), field, f"non-finite value {geom_all[row, col]}")
    none_key: Any
    if by_hash:
        keys = _token_hashes(tokens)
        order = np.argsort(keys, kind="stable")
        sorted_keys = keys[order]
        del keys
        same = np.flatnonzero(sorted_keys[1:] == sorted_keys[:-1])
        for k in same[:1]:
            if tokens[order[k]] == tokens[order[k + 1]]:
                raise SourceFormatError(str(path), tokens[order[k]].decode(), "token", "duplicate token")
        if len(same) or (sorted_keys == 0).any():
            raise _HashCollision
        none_key = np.int64(0)
    else:
        order = np.argsort(tokens, kind="stable")
        sorted_keys = tokens[order]
        dup = np.flatnonzero(sorted_keys[1:] == sorted_keys[:-1])
        if len(dup):
            raise SourceFormatError(str(path), sorted_keys[dup[0]].decode(), "token", "duplicate token")
        none_key = b""
    resolved = {}
    for key in ("prev", "next"):
        ref = acc.concat(key, np.zeros(0, dtype=np.int64 if by_hash else "S1"))
        resolved_out = np.full(len(ref), -1, dtype=np.int32)
        bad_ref = _resolve(ref, none_key, sorted_keys, order, resolved_out)
        if bad_ref >= 0:
            value = _field_of_record(path, chunk_chars, bad_ref, key)
            raise SourceFormatError(
                str(path), tokens[bad_ref].decode(), key, f"dangling token {value!r}: no such sample_annotation"
            )
        resolved[key] = resolved_out
        del ref
    del sorted_keys, order
    sample = acc.concat("sample", np.zeros(0, np.int32))
    instance = acc.concat("instance", np.zeros(0, np.int32))
    _check_unique_pairs(sample, instance, tokens, path)
    return AnnotationTable(
        token=tokens,
        sample=sample,
        instance=instance,
        translation=geom_all[:, 0:3],
        size=geom_all[:, 3:6],
        rotation=geom_all[:, 6:10],
        attributes=acc.concat("attr", np.zeros(0, np.uint64)),
        prev=resolved["prev"],
        next=resolved["next"],
    )


def _resolve(
    ref: NDArray[Any], none_key: Any, sorted_keys: NDArray[Any], order: NDArray[np.intp], out: NDArray[np.int32]
) -> int:
    """Write the annotation index of each reference into ``out`` (-1 for none).

    Returns:
        -1, or the index of the first record whose reference names no annotation.
    """
    has = ref != none_key
    if not has.any():
        return -1
    wanted = ref[has]
    pos = np.minimum(np.searchsorted(sorted_keys, wanted), len(sorted_keys) - 1)
    found = sorted_keys[pos] == wanted
    if not found.all():
        return int(np.flatnonzero(has)[int(np.argmin(found))])
    out[has] = order[pos].astype(np.int32)
    return -1


def _field_of_record(path: Path, chunk_chars: int, index: int, field: str) -> Any:
    """Re-read one field of record ``index`` (for error messages after the links were hashed)."""
    for i, rec in enumerate(iter_json_list(path, chunk_chars)):
        if i == index:
            return rec.get(field) if isinstance(rec, dict) else None
    return None


def _check_unique_pairs(
    sample: NDArray[np.int32], instance: NDArray[np.int32], tokens: NDArray[np.bytes_], path: Path
) -> None:
    key = sample.astype(np.int64) * (int(instance.max(initial=0)) + 1) + instance
    order = np.argsort(key, kind="stable")
    dup = key[order][1:] == key[order][:-1]
    if dup.any():
        k = int(order[int(np.argmax(dup)) + 1])
        raise SourceFormatError(
            str(path), tokens[k].decode(), "instance_token", "a second annotation of this instance in the same sample"
        )


def _diagnose_annotation(
    rd: RecordReader,
    rec: Any,
    i: int,
    sample_index: dict[str, int],
    instance_index: dict[str, int],
    attribute_index: dict[str, int],
) -> None:
    r = rd.obj(rec, i)
    rd.str_(r, i, "token", allow_empty=False)
    resolve_ref(sample_index, rd, r, i, "sample_token", "sample")
    resolve_ref(instance_index, rd, r, i, "instance_token", "instance")
    for field, n in (("translation", 3), ("size", 3), ("rotation", 4)):
        rd.floats(r, i, field, n)
    for tok in rd.str_list(r, i, "attribute_tokens"):
        if tok not in attribute_index:
            raise rd.error(r, i, "attribute_tokens", f"dangling token {tok!r}: no such attribute")
    rd.str_(r, i, "prev")
    rd.str_(r, i, "next")
