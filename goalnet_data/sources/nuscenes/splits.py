"""Scene splits and the prediction challenge split, as nuscenes-devkit 1.2.0 defines them.

Plain scene splits (:data:`SCENE_SPLITS`): ``train`` (700 scenes), ``val`` (150), ``test`` (150),
``mini_train`` (8), ``mini_val`` (2), ``train_detect`` / ``train_track`` (350 each). The scene-name lists
are those of the devkit's ``nuscenes/utils/splits.py`` (``create_splits_scenes()``), stored in
``scene_splits.json`` beside this module; a devkit test checks that the file still equals the devkit's.
A split of a version holds the split's scenes that the version contains, in scene-table order (e.g.
``mini_train`` of v1.0-trainval is its 8 mini scenes; ``test`` of v1.0-mini is empty).

Prediction challenge split (:data:`PREDICTION_SPLITS`), exactly ``get_prediction_challenge_split``:
the scene names of ``train`` in sorted name order, ``train`` = those from index 200 on, ``train_val`` =
the first 200, ``val`` / ``mini_train`` / ``mini_val`` = the scene split of that name; for each scene,
in that order, the entries of ``maps/prediction/prediction_scenes.json`` (``"<instance>_<sample>"``).
"""

from __future__ import annotations

import functools
import json
from importlib import resources
from pathlib import Path

from goalnet_data.errors import SourceFormatError
from goalnet_data.sources.nuscenes.jsonstream import load_json

SCENE_SPLITS = ("train", "val", "test", "mini_train", "mini_val", "train_detect", "train_track")
"""Plain scene splits."""

PREDICTION_SPLITS = ("mini_train", "mini_val", "train", "train_val", "val")
"""Prediction challenge splits."""

NUM_IN_TRAIN_VAL = 200
"""Scenes of ``train`` (sorted by name) that make the prediction ``train_val`` split."""

PREDICTION_SCENES = Path("maps") / "prediction" / "prediction_scenes.json"
"""The prediction split file, relative to the dataroot."""


@functools.cache
def split_scene_names() -> dict[str, tuple[str, ...]]:
    """The devkit's scene-name lists per plain split (in the devkit's order)."""
    text = resources.files(__package__).joinpath("scene_splits.json").read_text(encoding="utf-8")
    data = json.loads(text)
    return {name: tuple(data[name]) for name in SCENE_SPLITS}


def scene_names_of_split(split: str) -> tuple[str, ...]:
    """Scene names of a plain split.

    Raises:
        ValueError: unknown split name.
    """
    if split not in SCENE_SPLITS:
        raise ValueError(f"unknown scene split {split!r}; supported: {', '.join(SCENE_SPLITS)}")
    return split_scene_names()[split]


def prediction_split_scene_names(split: str) -> tuple[str, ...]:
    """Scene names of a prediction split, in the devkit's order.

    Raises:
        ValueError: unknown split name.
    """
    if split not in PREDICTION_SPLITS:
        raise ValueError(f"unknown prediction split {split!r}; supported: {', '.join(PREDICTION_SPLITS)}")
    if split == "train":
        return split_scene_names()["train"][NUM_IN_TRAIN_VAL:]
    if split == "train_val":
        return split_scene_names()["train"][:NUM_IN_TRAIN_VAL]
    return split_scene_names()[split]


def load_prediction_scenes(dataroot: str | Path) -> dict[str, list[tuple[str, str]]]:
    """Read ``maps/prediction/prediction_scenes.json``: scene name -> [(instance_token, sample_token)].

    Raises:
        SourceFormatError: missing or malformed file, an entry that is not ``"<instance>_<sample>"``.
    """
    path = Path(dataroot) / PREDICTION_SCENES
    data = load_json(path)
    if not isinstance(data, dict):
        raise SourceFormatError(str(path), "-", "-", f"expected a JSON object, got {type(data).__name__}")
    out: dict[str, list[tuple[str, str]]] = {}
    for name, entries in data.items():
        if not isinstance(entries, list):
            raise SourceFormatError(str(path), name, "-", "expected a list of '<instance>_<sample>' strings")
        pairs: list[tuple[str, str]] = []
        for k, entry in enumerate(entries):
            parts = entry.split("_") if isinstance(entry, str) else []
            if len(parts) != 2 or not parts[0] or not parts[1]:
                raise SourceFormatError(str(path), name, f"entry {k}", f"expected '<instance>_<sample>', got {entry!r}")
            pairs.append((parts[0], parts[1]))
        out[name] = pairs
    return out
