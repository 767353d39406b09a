"""Input files of the file-based sources: files given, and matching files under directories given."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path


def expand_inputs(inputs: Sequence[str | Path], matches: Callable[[Path], bool], what: str) -> list[Path]:
    """Files given, and files under directories given that ``matches`` (sorted), each once, in order.

    Args:
        inputs: files or directories.
        matches: which files under a directory are inputs.
        what: their description for messages (``.mcap files``).

    Raises:
        ValueError: an input does not exist, or a directory holds no matching file.
    """
    out: list[Path] = []
    for item in inputs:
        p = Path(item)
        if p.is_dir():
            found = sorted(q for q in p.rglob("*") if q.is_file() and matches(q))
            if not found:
                raise ValueError(f"{p}: no {what} in this directory")
            out.extend(found)
        elif p.is_file():
            out.append(p)
        else:
            raise ValueError(f"{p}: no such file or directory")
    seen: set[Path] = set()
    unique: list[Path] = []
    for p in out:
        if p.resolve() not in seen:
            seen.add(p.resolve())
            unique.append(p)
    return unique
