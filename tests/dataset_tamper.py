"""Tampered copies of a built dataset: the cases every reader must refuse (shared by the verify, CLI and fuzz tests).

Each case edits a copy of a dataset in place and names the manifest field (or word) the refusal must mention.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from goalnet_data.shards.manifest import MANIFEST_NAME


def load(ds: Path) -> dict[str, Any]:
    out: dict[str, Any] = json.loads((ds / MANIFEST_NAME).read_text())
    return out


def save(ds: Path, manifest: dict[str, Any]) -> None:
    (ds / MANIFEST_NAME).write_text(json.dumps(manifest, indent=2))


def first_shard(ds: Path) -> Path:
    return ds / load(ds)["shards"][0]["path"]


def _edit(fn: Callable[[dict[str, Any]], None]) -> Callable[[Path], None]:
    def apply(ds: Path) -> None:
        m = load(ds)
        fn(m)
        save(ds, m)

    return apply


def _flip(where: Callable[[int], int]) -> Callable[[Path], None]:
    def apply(ds: Path) -> None:
        shard = first_shard(ds)
        data = bytearray(shard.read_bytes())
        data[where(len(data))] ^= 0x10
        shard.write_bytes(bytes(data))

    return apply


def _truncate(ds: Path) -> None:
    shard = first_shard(ds)
    shard.write_bytes(shard.read_bytes()[:-100])


def _delete(ds: Path) -> None:
    first_shard(ds).unlink()


def _duplicate(m: dict[str, Any]) -> None:
    m["shards"].append(dict(m["shards"][0]))
    m["rows"] += m["shards"][0]["rows"]


def _rows(m: dict[str, Any]) -> None:
    m["shards"][0]["rows"] += 1
    m["rows"] += 1


def _climb(ds: Path) -> None:
    """The path climbs into a sibling dataset whose shard has the same bytes (sha, size and rows all match)."""
    other = ds.parent / f"{ds.name}-other"
    shutil.copytree(ds, other)
    m = load(ds)
    m["shards"][0]["path"] = f"../{other.name}/{m['shards'][0]['path']}"
    save(ds, m)


def _absolute(m: dict[str, Any]) -> None:
    m["shards"][0]["path"] = "/etc/passwd"


def _fifo_outside(ds: Path) -> None:
    """A path outside the root that would block forever if anything opened it."""
    fifo = ds.parent / f"{ds.name}-fifo"
    if not fifo.exists():
        os.mkfifo(fifo)
    m = load(ds)
    m["shards"][0]["path"] = f"shards/../../{fifo.name}"
    save(ds, m)


def _symlink_out(ds: Path) -> None:
    """shards/<shard> becomes a symlink to an identical copy outside the root."""
    shard = first_shard(ds)
    outside = ds.parent / f"{ds.name}-outside.arrow"
    shutil.copy(shard, outside)
    shard.unlink()
    shard.symlink_to(outside)


@dataclass(frozen=True)
class Tamper:
    name: str
    apply: Callable[[Path], None]
    mentions: str  # the field (or word) the one-line refusal names


CASES: tuple[Tamper, ...] = (
    Tamper("bit-flip-middle", _flip(lambda n: n // 2), "sha256"),
    Tamper("bit-flip-footer", _flip(lambda n: n - 12), "sha256"),
    Tamper("truncated", _truncate, "bytes"),
    Tamper("deleted-shard", _delete, "missing"),
    Tamper("wrong-sha", _edit(lambda m: m["shards"][0].update(sha256="sha256:" + "0" * 64)), "sha256"),
    Tamper("wrong-size", _edit(lambda m: m["shards"][0].update(bytes=m["shards"][0]["bytes"] + 1)), "bytes"),
    Tamper("wrong-shard-rows", _edit(_rows), "rows"),
    Tamper("wrong-total", _edit(lambda m: m.update(rows=m["rows"] + 7)), "rows"),
    Tamper("one-record-batch", _edit(lambda m: m["shards"][0].update(record_batches=1)), "record_batches"),
    Tamper("no-scenes", _edit(lambda m: m["shards"][0].update(scenes=[])), "scenes"),
    Tamper("duplicate-entry", _edit(_duplicate), "duplicate"),
    Tamper("climbing-path", _climb, "not allowed"),
    Tamper("absolute-path", _edit(_absolute), "absolute"),
    Tamper("fifo-outside", _fifo_outside, "not allowed"),
    Tamper("symlink-outside", _symlink_out, "outside the dataset root"),
    Tamper(
        "train-eligible-edited",
        _edit(lambda m: m["statistics"]["counters"].update(train_selected_rows=1)),
        "statistics",
    ),
    Tamper("dataset-id-edited", _edit(lambda m: m.update(dataset_id="gds-" + "1" * 32)), "dataset_id"),
    Tamper("source-edited", _edit(lambda m: m["source"].update(kind="other")), "build_fingerprint"),
    Tamper("schema-fingerprint", _edit(lambda m: m["schema"].update(fingerprint="sha256:" + "2" * 64)), "fingerprint"),
    Tamper("not-json", lambda ds: (ds / MANIFEST_NAME).write_text("{not json"), "not valid JSON"),
    Tamper("deep-json", lambda ds: (ds / MANIFEST_NAME).write_text("[" * 5000 + "]" * 5000), "manifest"),
    Tamper("rows-a-string", _edit(lambda m: m.update(rows="12")), "rows"),
    Tamper("files-climb", _edit(lambda m: m["files"].append("../../etc/passwd")), "files"),
)


def tampered_copy(clean: Path, dest: Path, case: Tamper) -> Path:
    shutil.copytree(clean, dest, symlinks=True)
    case.apply(dest)
    return dest
