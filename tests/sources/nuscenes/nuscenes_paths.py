"""Where the real nuScenes-mini copy and the devkit's python are (both optional)."""

from __future__ import annotations

import os
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]
REALDATA_MINI = Path(os.environ.get("GOALNET_NUSCENES_MINI", REPO.parent / "shared" / "realdata" / "nuscenes-mini"))
DEVKIT_SCRIPT = Path(__file__).with_name("devkit_reference.py")


def devkit_python() -> Path | None:
    """The devkit virtualenv's python (``GOALNET_DEVKIT_PYTHON`` or ``.venv-devkit/bin/python``), if it exists."""
    env = os.environ.get("GOALNET_DEVKIT_PYTHON")
    cand = Path(env) if env else REPO / ".venv-devkit" / "bin" / "python"
    return cand if cand.exists() else None


def has_realdata() -> bool:
    """Whether the nuScenes-mini dataroot is present."""
    return (REALDATA_MINI / "v1.0-mini" / "scene.json").is_file()
