"""Which tables folder of a nuScenes-format dataroot to read.

nuscenes-devkit reads any version folder, and other datasets ship in the nuScenes format under their own names
(Lyft Level 5 ``v1.01-train``, TIER IV T4 datasets). So a version is any folder name under the dataroot that
holds the tables (``scene.json``); :data:`OFFICIAL_VERSIONS` are only the names nuScenes itself uses. Without a
version, the dataroot's one tables folder is taken; several are an error that lists them.
"""

from __future__ import annotations

from pathlib import Path

from goalnet_data.errors import SourceFormatError

OFFICIAL_VERSIONS = ("v1.0-mini", "v1.0-trainval", "v1.0-test")
"""The nuScenes release names (any other folder name is accepted too)."""

MARKER_TABLE = "scene.json"
"""A folder holding this file is a tables folder."""


def tables_folders(dataroot: str | Path) -> list[str]:
    """Names of the folders directly under ``dataroot`` that hold the tables, sorted."""
    root = Path(dataroot)
    if not root.is_dir():
        return []
    return sorted(p.name for p in root.iterdir() if p.is_dir() and (p / MARKER_TABLE).is_file())


def check_version_name(dataroot: str | Path, version: str) -> None:
    """A version must be one plain folder name (no separators, not ``.``/``..``, not hidden).

    Raises:
        SourceFormatError: the name would leave the dataroot or is empty.
    """
    bad = not version or version in (".", "..") or version.startswith(".") or "/" in version or "\\" in version
    if bad or "\x00" in version:
        raise SourceFormatError(
            str(dataroot), repr(version), "version", "a version is the name of one folder in the dataroot"
        )


def version_dir(dataroot: str | Path, version: str) -> Path:
    """``<dataroot>/<version>``, checked to be a tables folder.

    Raises:
        SourceFormatError: a bad name, or no tables folder of that name (the message lists those present).
    """
    root = Path(dataroot)
    check_version_name(root, version)
    vdir = root / version
    if not (vdir / MARKER_TABLE).is_file():
        present = tables_folders(root)
        what = "no such folder in the dataroot" if not vdir.is_dir() else f"the folder has no {MARKER_TABLE}"
        listing = f"tables folders here: {', '.join(present)}" if present else "the dataroot has no tables folder"
        raise SourceFormatError(str(vdir), version, "version", f"{what}; {listing}")
    return vdir


def resolve_version(dataroot: str | Path, version: str | None) -> str:
    """``version`` checked, or the dataroot's only tables folder when ``version`` is None.

    Raises:
        SourceFormatError: no tables folder, several (listed: pass ``--version``), or a bad ``version``.
    """
    if version is not None:
        version_dir(dataroot, version)
        return version
    found = tables_folders(dataroot)
    if len(found) == 1:
        return found[0]
    if not found:
        raise SourceFormatError(
            str(dataroot), "-", "version", f"no tables folder (a folder with {MARKER_TABLE}) in the dataroot"
        )
    raise SourceFormatError(
        str(dataroot), "-", "version", f"several tables folders: {', '.join(found)}; pass --version NAME"
    )
