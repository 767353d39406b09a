"""``goalnet-data validate``: recompute every hash and check schema and row counts against the manifest."""

from __future__ import annotations

import hashlib

from goalnet_data.errors import GoalnetError
from goalnet_data.shards import schema as S
from goalnet_data.shards.dataset import ShardDataset, open_dataset


def validate_dataset(uri: str) -> tuple[ShardDataset | None, list[str]]:
    """Check a dataset; returns it (None if the manifest itself is unusable) and the problems found."""
    try:
        ds = open_dataset(uri)
    except GoalnetError as exc:
        return None, [str(exc)]
    problems: list[str] = []
    fs = ds.filesystem
    total = 0
    for i, shard in enumerate(ds.shards):
        path = ds.shard_path(shard)
        info = fs.get_file_info(path)
        if info.type.name != "File":
            problems.append(f"{path}: missing (listed in the manifest)")
            continue
        if info.size != shard.bytes:
            problems.append(f"{path}: {info.size} bytes, manifest says {shard.bytes} (truncated or replaced)")
        h = hashlib.sha256()
        with fs.open_input_stream(path) as fh:
            while block := fh.read(1 << 20):
                h.update(block)
        digest = "sha256:" + h.hexdigest()
        if digest != shard.sha256:
            problems.append(f"{path}: sha256 {digest[:23]}... does not match the manifest's {shard.sha256[:23]}...")
            continue
        try:
            reader = ds.open_shard(i)
            rows = sum(reader.get_batch(b).num_rows for b in range(reader.num_record_batches))
            expected = S.arrow_schema()
            if not reader.schema.remove_metadata().equals(expected.remove_metadata(), check_metadata=False):
                problems.append(f"{path}: columns differ from schema {S.SCHEMA_NAME} {S.SCHEMA_VERSION}")
        except (GoalnetError, OSError, ValueError) as exc:
            problems.append(f"{path}: cannot be read: {exc}")
            continue
        if rows != shard.rows:
            problems.append(f"{path}: {rows} rows, manifest says {shard.rows}")
        total += rows
    declared = ds.manifest.raw.get("rows")
    if not problems and declared is not None and declared != total:
        problems.append(f"manifest rows {declared} != sum of shard rows {total}")
    return ds, problems
