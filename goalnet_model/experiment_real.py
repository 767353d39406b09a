"""Synthetic -> real: the real evaluation sets of the experiment, per-actor metrics and bootstrap intervals.

The models trained on synthetic City 1 are evaluated on real recorded data when it is present: the
nuScenes-mini reconstruction (its prediction ``mini_val`` split, and every evaluation row of its 10 scenes), the
raw Argoverse 2 scenario(s) (``--source av2``), the raw Waymo Open Motion scenarios (``--source womd``) and the
real MCAP logs (goalnet contract v1). The MCAP set holds the AV2 and WOMD scenarios again, converted (plus
CommonRoad logs), and mini_val is a subset of the 10 scenes, so those rows are not independent evidence:
:attr:`RealSet.same_scenes` names the overlap and the table says so. A set whose input directory is missing is
reported as absent; the experiment runs without any of them.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from goalnet_model.evaluate import accumulate_metrics
from goalnet_model.loader import ShardStream
from goalnet_model.predictor import Predictor

log = logging.getLogger(__name__)

REALDATA_ENV = "GOALNET_REALDATA"
"""Environment variable naming a folder with ``nuscenes-mini/``, ``av2/``, ``womd/`` and ``mcap/``; overrides the
TOML's paths."""

BOOTSTRAP_METRICS = ("min1_ade", "min5_ade", "expected_ade")


@dataclasses.dataclass(frozen=True)
class RealSet:
    """One real evaluation set.

    Attributes:
        key: short name (``nuscenes-mini``, ``nuscenes-mini-all``, ``av2``, ``womd``, ``mcap``).
        label: how the tables name it.
        source: the ``goalnet-data build --source`` name (``nuscenes``, ``av2``, ``womd``, ``mcap``).
        path: input directory.
        build_args: extra ``goalnet-data build`` arguments.
        same_scenes: keys of the other sets that hold (some of) the same scenes: in another format (MCAP vs AV2 /
            WOMD) or as a subset (nuScenes-mini ``mini_val`` of all 10 scenes).
    """

    key: str
    label: str
    source: str
    path: Path
    build_args: tuple[str, ...] = ()
    same_scenes: tuple[str, ...] = ()

    @property
    def input_flag(self) -> str:
        """The build flag naming the input: ``--dataroot`` (nuScenes, AV2) or ``--input`` (MCAP, WOMD)."""
        return "--dataroot" if self.source in ("nuscenes", "av2") else "--input"

    @property
    def present(self) -> bool:
        """Whether the input directory exists."""
        return self.path.is_dir()


REAL_SPECS: tuple[tuple[str, str, str, str, str, tuple[str, ...], tuple[str, ...]], ...] = (
    ("nuscenes_mini", "nuscenes-mini", "nuscenes-mini", "nuScenes-mini (prediction mini_val)", "nuscenes",
     ("--version", "v1.0-mini", "--split", "prediction:mini_val"), ("nuscenes-mini-all",)),
    ("nuscenes_mini_all", "nuscenes-mini-all", "nuscenes-mini", "nuScenes-mini (all 10 scenes)", "nuscenes",
     ("--version", "v1.0-mini"), ("nuscenes-mini",)),
    ("av2", "av2", "av2", "Argoverse 2 (raw scenario files)", "av2", (), ("mcap",)),
    ("womd", "womd", "womd", "Waymo Open Motion (raw TFRecords)", "womd", (), ("mcap",)),
    ("mcap", "mcap", "mcap", "real MCAP logs (AV2, WOMD, CommonRoad)", "mcap", (), ("av2", "womd")),
)  # fmt: skip
"""(``[data]`` field, key, folder name under GOALNET_REALDATA, label, source, build args, same scenes as).

``nuscenes-mini-all`` is every evaluation row of the 10 nuScenes-mini scenes (no model trains on real data, so
all of them are test rows: about 20x the actors of ``mini_val``, which it contains)."""


def real_sets(data: dict[str, Any], base: Path) -> list[RealSet]:
    """The real sets named in an experiment's ``[data]`` (``nuscenes_mini``, ``av2``, ``womd``, ``mcap``).

    Paths are relative to ``base`` (the repository root); with ``GOALNET_REALDATA=DIR`` each set is
    ``DIR/<key>`` instead. ``same_scenes`` lists only the overlapping sets that the experiment names.
    """
    env = os.environ.get(REALDATA_ENV)
    named = {key for field, key, *_ in REAL_SPECS if field in data}
    out: list[RealSet] = []
    for field, key, folder, label, source, args, same in REAL_SPECS:
        if field not in data:
            continue
        path = Path(env) / folder if env else (base / str(data[field])).resolve()
        out.append(RealSet(key, label, source, path, args, tuple(k for k in same if k in named)))
    return out


def build_real(real: RealSet, work: Path, pipeline: str) -> Path | None:
    """Build the set's shards under ``work`` (reused when a manifest exists); None when its input is absent."""
    if not real.present:
        log.info("%s: %s absent, its rows are marked absent", real.key, real.path)
        return None
    out = work / f"real-{real.key}"
    if not (out / "manifest.json").exists():
        cmd = [sys.executable, "-m", "goalnet_data.cli", "build", "--source", real.source, real.input_flag]
        cmd.append(str(real.path))
        cmd += [*real.build_args, "--out", str(out), "--pipeline", pipeline, "--quiet", "--overwrite"]
        log.info("$ %s", " ".join(cmd[2:]))
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return out


def evaluate_with_arrays(
    model: Predictor, stream: ShardStream, device: torch.device
) -> tuple[dict[str, Any], dict[str, list[float]]]:
    """The metric summary over a stream plus the per-actor values of :data:`BOOTSTRAP_METRICS`."""
    acc = accumulate_metrics(model, stream, device)
    arrays = acc.arrays()
    per_actor = {k: [float(v) for v in arrays[k]] for k in BOOTSTRAP_METRICS} if arrays else {}
    return acc.summary(), per_actor


def bootstrap_ci(
    values: NDArray[np.floating], resamples: int = 2000, level: float = 0.95, seed: int = 0
) -> tuple[float, float, float]:
    """(mean, low, high): the percentile bootstrap interval of the mean over actors.

    Raises:
        ValueError: no values.
    """
    v = np.asarray(values, dtype=np.float64)
    if len(v) == 0:
        raise ValueError("bootstrap_ci: no values")
    rng = np.random.default_rng(seed)
    means = v[rng.integers(0, len(v), (resamples, len(v)))].mean(axis=1)
    lo, hi = np.quantile(means, [(1 - level) / 2, 1 - (1 - level) / 2])
    return float(v.mean()), float(lo), float(hi)
