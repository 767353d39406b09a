"""Reading datasets: by manifest, from a local path or any pyarrow filesystem URI (``s3://...``)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import pyarrow as pa
import pyarrow.fs as pafs

from goalnet_data.errors import SchemaVersionError
from goalnet_data.shards import schema as S
from goalnet_data.shards.manifest import MANIFEST_NAME, Manifest, ManifestError, ShardInfo, parse_manifest


@dataclass(frozen=True)
class ShardDataset:
    """A dataset opened through its manifest.

    Attributes:
        root: the dataset directory (path within ``filesystem``).
        filesystem: where it lives.
        manifest: the parsed manifest.
    """

    root: str
    filesystem: pafs.FileSystem
    manifest: Manifest

    @property
    def shards(self) -> tuple[ShardInfo, ...]:
        """Shards in manifest order."""
        return self.manifest.shards

    def shard_path(self, shard: ShardInfo) -> str:
        """Full path of a shard within the filesystem."""
        return f"{self.root.rstrip('/')}/{shard.path}"

    def open_shard(self, index: int) -> pa.ipc.RecordBatchFileReader:
        """Random-access reader over one shard; checks its schema metadata against the manifest."""
        shard = self.shards[index]
        path = self.shard_path(shard)
        reader = pa.ipc.open_file(self.filesystem.open_input_file(path))
        meta = S.read_metadata(reader.schema, path)
        want = self.manifest.schema.get("fingerprint")
        if meta.get("fingerprint") != want:
            raise SchemaVersionError(f"{path}: schema fingerprint {meta.get('fingerprint')} != manifest's {want}")
        return reader

    def read_shard(self, index: int) -> pa.Table:
        """One shard as a table."""
        return self.open_shard(index).read_all()

    def iter_batches(self) -> Iterator[pa.RecordBatch]:
        """Every record batch, shard by shard."""
        for i in range(len(self.shards)):
            reader = self.open_shard(i)
            for b in range(reader.num_record_batches):
                yield reader.get_batch(b)

    def read_all(self) -> pa.Table:
        """The whole dataset as one table (small datasets only)."""
        tables = [self.read_shard(i) for i in range(len(self.shards))]
        if not tables:
            return pa.Table.from_batches([], schema=S.arrow_schema())
        return pa.concat_tables(tables)


def open_dataset(uri: str) -> ShardDataset:
    """Open a dataset directory by local path or filesystem URI.

    Raises:
        ManifestError: no or malformed manifest.
        SchemaVersionError: unsupported schema version.
    """
    if "://" in uri:
        fs, root = pafs.FileSystem.from_uri(uri)
    else:
        fs, root = pafs.LocalFileSystem(), str(uri)
    path = f"{root.rstrip('/')}/{MANIFEST_NAME}"
    try:
        with fs.open_input_stream(path) as fh:
            text = fh.read().decode()
    except (FileNotFoundError, OSError) as exc:
        raise ManifestError(f"{path}: no manifest: not a goalnet dataset ({exc})") from None
    return ShardDataset(root, fs, parse_manifest(text, path))
