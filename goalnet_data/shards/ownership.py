"""What a build owns in its ``--out``, and the lock that keeps a second build out.

- :class:`BuildJournal` (``_build/journal.jsonl``): every file a build is about to create is appended (and
  fsynced) *before* the file exists, so even a build killed mid-write leaves a record of what is its own. The
  manifest's ``files`` lists what the finished build wrote. A later build removes only files named there
  (plus the ``.<name>.*.tmp`` temporaries of those names) and refuses, listing them, when anything else is in
  the way: a user's ``shards/notes.txt`` or a ``shards/shard-00000.arrow`` it never wrote.
- :class:`BuildLock` (``_build/lock``): an exclusive ``fcntl.flock`` held for the whole build. The kernel drops
  it when the holder dies, however it dies (``kill -9`` included), so a lock file left behind is stale exactly
  when it can be locked; the pid recorded in it is reported and the lock is taken over.
"""

from __future__ import annotations

import errno
import fcntl
import json
import logging
import os
import re
from collections.abc import Collection
from pathlib import Path
from types import TracebackType

from goalnet_data.errors import GoalnetError
from goalnet_data.shards.manifest import BUILD_DIR, CARD_NAME, MANIFEST_NAME, SHARD_DIR
from goalnet_data.shards.storage import UnsafePathError, check_relative

log = logging.getLogger(__name__)

JOURNAL_NAME = "journal.jsonl"
LOCK_NAME = "lock"
MAX_JOURNAL_BYTES = 64 << 20
_TMP = re.compile(r"^\.(?P<name>.+)\.[^.]+\.tmp$")


class BuildLockedError(GoalnetError):
    """Another build is writing into the same ``--out``."""


class ForeignFilesError(GoalnetError):
    """Files the build did not write are where it would write."""


def _open_mode(path: Path, flags: int) -> int:
    """``os.open`` that never follows a symlink (a planted ``_build/lock`` link must not truncate its target)."""
    try:
        return os.open(path, flags | os.O_NOFOLLOW, 0o666)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise ForeignFilesError(f"{path}: is a symlink goalnet did not write; remove it") from None
        raise


class BuildLock:
    """An exclusive, non-blocking ``flock`` on ``<out>/_build/lock`` (see the module docstring)."""

    def __init__(self, out: Path) -> None:
        """Not taken until :meth:`acquire` (or ``with``)."""
        self.path = out / BUILD_DIR / LOCK_NAME
        self._fd: int | None = None

    def acquire(self) -> None:
        """Take the lock, taking over a stale one.

        Raises:
            BuildLockedError: a live build holds it.
        """
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = _open_mode(self.path, os.O_RDWR | os.O_CREAT)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EAGAIN, errno.EACCES):
                raise BuildLockedError(
                    f"{self.path.parent.parent}: another build (pid {self._holder()}) is writing here; wait for it or "
                    "choose another --out"
                ) from None
            raise
        previous = self._holder()
        if previous:
            log.warning("%s: taking over the stale lock of build pid %s (it is no longer running)", self.path, previous)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        self._fd = fd

    def _holder(self) -> str:
        try:
            return self.path.read_text().strip()[:20]
        except OSError:
            return ""

    def release(self) -> None:
        """Drop the lock (the file stays; an unlocked file is a free lock)."""
        if self._fd is not None:
            os.ftruncate(self._fd, 0)
            fcntl.flock(self._fd, fcntl.LOCK_UN)
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> BuildLock:
        self.acquire()
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.release()


class BuildJournal:
    """``<out>/_build/journal.jsonl``: relative paths of every file a build created or is about to create."""

    def __init__(self, out: Path) -> None:
        """Open (not create) the journal of ``out``."""
        self.out = out
        self.path = out / BUILD_DIR / JOURNAL_NAME

    def entries(self) -> set[str]:
        """Recorded paths (lines that are not a safe relative path are ignored: they own nothing)."""
        if not self.path.is_file() or self.path.stat().st_size > MAX_JOURNAL_BYTES:
            return set()
        out: set[str] = set()
        for line in self.path.read_text(errors="replace").splitlines():
            try:
                rel = json.loads(line)
                if isinstance(rel, str):
                    check_relative(rel, str(self.path))
                    out.add(rel)
            except (ValueError, RecursionError, UnsafePathError):
                continue
        return out

    def record(self, rel: str) -> None:
        """Append ``rel`` and fsync, before the file is created."""
        check_relative(rel, str(self.path))
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = _open_mode(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT)
        with os.fdopen(fd, "a") as fh:
            fh.write(json.dumps(rel) + "\n")
            fh.flush()
            os.fsync(fh.fileno())

    def clear(self) -> None:
        """Remove the journal (after every file it names is gone)."""
        self.path.unlink(missing_ok=True)


BUILD_FILES = (f"{BUILD_DIR}/{JOURNAL_NAME}", f"{BUILD_DIR}/{LOCK_NAME}")


def owned(out: Path, manifest_files: tuple[str, ...]) -> set[str]:
    """Every relative path a build of ``out`` wrote.

    That is the journal, the manifest's ``files`` and the build's own bookkeeping files.
    """
    names = BuildJournal(out).entries() | set(BUILD_FILES) | {MANIFEST_NAME}
    for rel in manifest_files:
        try:
            check_relative(rel, str(out / MANIFEST_NAME))
            names.add(rel)
        except UnsafePathError:
            continue
    return names


def _is_owned(rel: str, mine: set[str]) -> bool:
    if rel in mine:
        return True
    parent, _, name = rel.rpartition("/")
    m = _TMP.match(name)
    return m is not None and (f"{parent}/{m['name']}" if parent else m["name"]) in mine


def in_the_way(out: Path) -> list[Path]:
    """Every existing file where a build writes: ``shards/``, ``_build/``, the manifest and the card."""
    found: list[Path] = []
    for sub in (SHARD_DIR, BUILD_DIR):
        d = out / sub
        if d.is_symlink() or (d.exists() and not d.is_dir()):
            found.append(d)
        elif d.is_dir():
            found.extend(sorted(d.iterdir()))
    for name in (MANIFEST_NAME, CARD_NAME):
        if (out / name).exists() or (out / name).is_symlink():
            found.append(out / name)
    return found


def foreign(out: Path, mine: set[str]) -> list[str]:
    """Files in the way (:func:`in_the_way`) that are not the build's own."""
    bad = []
    for p in in_the_way(out):
        rel = p.relative_to(out).as_posix()
        if p.is_symlink() or not p.is_file() or not _is_owned(rel, mine):
            bad.append(rel)
    return bad


def remove_owned(out: Path, mine: set[str], keep: Collection[str] = ()) -> None:
    """Delete the build's own files in the way except ``keep`` (manifest first: the dataset stops existing)."""
    manifest = out / MANIFEST_NAME
    if MANIFEST_NAME not in keep and manifest.is_file() and not manifest.is_symlink():
        manifest.unlink()
    for p in in_the_way(out):
        rel = p.relative_to(out).as_posix()
        if rel in keep or rel in BUILD_FILES or p.is_symlink() or not p.is_file():
            continue
        if _is_owned(rel, mine):
            p.unlink()


def refuse_foreign(out: Path, mine: set[str]) -> None:
    """Raise :class:`ForeignFilesError` listing files in the way that the build did not write."""
    bad = foreign(out, mine)
    if bad:
        more = f" and {len(bad) - 5} more" if len(bad) > 5 else ""
        raise ForeignFilesError(
            f"{out}: holds files goalnet did not write where a build writes ({', '.join(bad[:5])}{more}); "
            "move them or choose another --out (--overwrite never deletes them)"
        )
