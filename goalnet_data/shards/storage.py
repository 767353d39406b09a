"""Where a dataset lives: a pyarrow filesystem and a root inside it, and the one rule for paths under the root.

Every path a manifest names is *relative* to the dataset root and is resolved by :meth:`DatasetLocation.resolve`
before a single byte is opened: no absolute paths, no ``..`` or ``.`` parts, no backslashes, no URI schemes,
nothing but ``[A-Za-z0-9._-]`` in a name, and on the local filesystem the real path (symlinks followed) must stay
inside the real root. Local paths and any ``pyarrow.fs`` URI (``s3://bucket/prefix?endpoint_override=...``) go
through the same class, so readers never branch on where the data is.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass

import pyarrow as pa
import pyarrow.fs as pafs

from goalnet_data.errors import GoalnetError

_PART = re.compile(r"^[A-Za-z0-9_-][A-Za-z0-9._-]{0,199}$")


class UnsafePathError(GoalnetError):
    """A manifest names a path that is not strictly inside the dataset root."""


def check_relative(rel: str, where: str) -> tuple[str, ...]:
    """The parts of a safe relative path; raises :class:`UnsafePathError` naming ``where`` otherwise."""
    if not rel or len(rel) > 1000:
        raise UnsafePathError(f"{where}: path {rel[:80]!r}: empty or too long")
    if rel.startswith(("/", "\\")) or "://" in rel or re.match(r"^[A-Za-z]:", rel):
        raise UnsafePathError(f"{where}: path {rel[:80]!r}: absolute or a URI; manifest paths are relative to the root")
    parts = tuple(rel.split("/"))
    for part in parts:
        if part in ("", ".", "..") or not _PART.match(part):
            raise UnsafePathError(
                f"{where}: path {rel[:80]!r}: part {part[:40]!r} is not allowed (no '..', '.', empty parts, "
                "hidden names or characters outside [A-Za-z0-9._-])"
            )
    return parts


@dataclass(frozen=True)
class DatasetLocation:
    """A dataset root on a pyarrow filesystem.

    Attributes:
        uri: what the user gave (local path or URI), for messages.
        filesystem: the filesystem.
        root: the root's path within ``filesystem`` (no trailing slash).
    """

    uri: str
    filesystem: pafs.FileSystem
    root: str

    @classmethod
    def from_uri(cls, uri: str) -> DatasetLocation:
        """A local path or a pyarrow filesystem URI.

        Raises:
            GoalnetError: the URI names no filesystem pyarrow knows, or its options are invalid.
        """
        text = str(uri)
        if "://" in text:
            try:
                fs, root = pafs.FileSystem.from_uri(text)
            except (pa.ArrowException, ValueError, OSError) as exc:
                raise GoalnetError(f"{text}: cannot open this filesystem URI: {exc}") from None
            return cls(text, fs, root.rstrip("/"))
        root = os.path.abspath(text)
        return cls(text, pafs.LocalFileSystem(), root.rstrip("/") or "/")

    @property
    def is_local(self) -> bool:
        """Whether the root is on the local filesystem (symlinks apply)."""
        return isinstance(self.filesystem, pafs.LocalFileSystem)

    def join(self, rel: str) -> str:
        """``root/rel`` without any check (for names this code chose, like ``manifest.json``)."""
        return f"{self.root}/{rel}" if self.root != "/" else f"/{rel}"

    def resolve(self, rel: str, where: str) -> str:
        """The full path of a manifest-named ``rel``, strictly inside the root (see the module docstring).

        Raises:
            UnsafePathError: ``rel`` is absolute, climbs, or (local) a symlink leads outside the root.
        """
        check_relative(rel, where)
        path = self.join(rel)
        if self.is_local:
            real_root = os.path.realpath(self.root)
            real = os.path.realpath(path)
            if os.path.commonpath([real_root, real]) != real_root or real == real_root:
                raise UnsafePathError(f"{where}: path {rel!r} resolves to {real}, outside the dataset root {real_root}")
        return path

    def file_size(self, path: str) -> int | None:
        """Size of a regular file, or None when there is none."""
        info = self.filesystem.get_file_info(path)
        if info.type != pafs.FileType.File:
            return None
        return int(info.size) if info.size is not None else None

    def mtime_ns(self, path: str) -> int:
        """Modification time (0 when the filesystem has none)."""
        info = self.filesystem.get_file_info(path)
        return int(info.mtime_ns or 0)

    def read_bytes(self, path: str, limit: int) -> bytes:
        """A whole small file, refused when larger than ``limit``.

        Raises:
            FileNotFoundError: no such file.
            GoalnetError: larger than ``limit``.
        """
        size = self.file_size(path)
        if size is None:
            raise FileNotFoundError(path)
        if size > limit:
            raise GoalnetError(f"{path}: {size} bytes, more than the {limit} this file may have")
        with self.filesystem.open_input_stream(path) as fh:
            data: bytes = fh.read(size + 1)  # what the file holds (a read of n allocates n bytes up front)
        if len(data) > limit:
            raise GoalnetError(f"{path}: grew past the {limit} bytes this file may have while it was read")
        return data
