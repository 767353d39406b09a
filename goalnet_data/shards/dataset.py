"""Reading datasets: by manifest, from a local path or any pyarrow filesystem URI (``s3://...``).

:func:`open_dataset` verifies by default (:mod:`goalnet_data.shards.verify`): every shard's size, sha256,
schema, record batches, rows and scenes, and the manifest's totals, before a row is returned.
``verify=False`` is the documented opt-out (``--no-verify`` on the CLIs); paths are checked either way.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import pyarrow as pa

from goalnet_data.errors import GoalnetError
from goalnet_data.shards import schema as S
from goalnet_data.shards.manifest import (
    MANIFEST_NAME,
    MAX_MANIFEST_BYTES,
    Manifest,
    ManifestError,
    ShardInfo,
    parse_manifest,
)
from goalnet_data.shards.storage import DatasetLocation
from goalnet_data.shards.verify import DatasetIntegrityError, check_schema, check_shard, shard_path, verify_dataset


@dataclass(frozen=True)
class ShardDataset:
    """A dataset opened through its manifest.

    Attributes:
        location: filesystem and root.
        manifest: the parsed manifest.
        verify: check each shard against the manifest before reading it.
    """

    location: DatasetLocation
    manifest: Manifest
    verify: bool = True
    _checked: set[int] = field(default_factory=set, compare=False, repr=False)

    @property
    def root(self) -> str:
        """The dataset directory (path within the filesystem)."""
        return self.location.root

    @property
    def uri(self) -> str:
        """The local path or URI the dataset was opened by."""
        return self.location.uri

    @property
    def shards(self) -> tuple[ShardInfo, ...]:
        """Shards in manifest order."""
        return self.manifest.shards

    def shard_path(self, shard: ShardInfo) -> str:
        """Full path of a shard, strictly inside the root.

        Raises:
            UnsafePathError: the manifest's path leaves the root.
        """
        return shard_path(self.location, shard, self.shards.index(shard))

    def verify_all(self) -> None:
        """Check every shard and the manifest's totals now (no-op with ``verify=False``).

        Raises:
            DatasetIntegrityError: one line naming the shard or the manifest, and the field.
        """
        if self.verify:
            verify_dataset(self)
            self._checked.update(range(len(self.shards)))

    def open_shard(self, index: int) -> pa.ipc.RecordBatchFileReader:
        """Random-access reader over one shard, verified first (unless ``verify=False``).

        Raises:
            DatasetIntegrityError: the shard does not match the manifest, or cannot be read.
            SchemaVersionError: another schema.
        """
        shard = self.shards[index]
        if self.verify and index not in self._checked:
            problems, _ = check_shard(self, index)
            if problems:
                raise DatasetIntegrityError(problems[0])
            self._checked.add(index)
        path = shard_path(self.location, shard, index)
        try:
            reader = pa.ipc.open_file(self.location.filesystem.open_input_file(path))
        except FileNotFoundError:
            raise DatasetIntegrityError(f"{path}: field path: missing (listed in the manifest)") from None
        except (pa.ArrowException, OSError) as exc:
            raise DatasetIntegrityError(f"{path}: cannot be read: {exc}") from None
        check_schema(reader.schema, self.manifest, path)
        return reader

    def get_batch(self, reader: pa.ipc.RecordBatchFileReader, index: int, batch: int) -> pa.RecordBatch:
        """One record batch, with Arrow's read errors as one-line :class:`DatasetIntegrityError`."""
        try:
            out: pa.RecordBatch = reader.get_batch(batch)
            out.validate(full=True)  # cheap next to decompression; never hand out offsets that point anywhere
        except (pa.ArrowException, OSError, IndexError) as exc:
            path = self.location.join(self.shards[index].path)
            raise DatasetIntegrityError(f"{path}: record batch {batch}: cannot be read: {exc}") from None
        return out

    def read_shard(self, index: int) -> pa.Table:
        """One shard as a table."""
        reader = self.open_shard(index)
        batches = [self.get_batch(reader, index, b) for b in range(reader.num_record_batches)]
        return pa.Table.from_batches(batches, schema=reader.schema)

    def iter_batches(self) -> Iterator[pa.RecordBatch]:
        """Every record batch, shard by shard."""
        for i in range(len(self.shards)):
            reader = self.open_shard(i)
            for b in range(reader.num_record_batches):
                yield self.get_batch(reader, i, b)

    def read_all(self) -> pa.Table:
        """The whole dataset as one table (small datasets only)."""
        tables = [self.read_shard(i) for i in range(len(self.shards))]
        if not tables:
            return pa.Table.from_batches([], schema=S.arrow_schema())
        return pa.concat_tables(tables)


def open_dataset(uri: str, verify: bool = True) -> ShardDataset:
    """Open a dataset directory by local path or filesystem URI.

    Args:
        uri: local path or pyarrow filesystem URI of the dataset root.
        verify: check shards against the manifest before reading them (see the module docstring).

    Raises:
        ManifestError: no or malformed manifest.
        SchemaVersionError: unsupported schema version.
    """
    location = DatasetLocation.from_uri(str(uri))
    path = location.join(MANIFEST_NAME)
    try:
        text = location.read_bytes(path, MAX_MANIFEST_BYTES)
    except (FileNotFoundError, NotADirectoryError):
        raise ManifestError(f"{path}: no manifest: not a goalnet dataset (or its build has not finished)") from None
    except (OSError, pa.ArrowException) as exc:
        raise ManifestError(f"{path}: cannot read the manifest: {exc}") from None
    except GoalnetError as exc:
        raise ManifestError(str(exc)) from None
    return ShardDataset(location, parse_manifest(text, path), verify)
