"""Run checkpoints: ``checkpoint.pt`` (tensors only, loaded with ``weights_only=True``) + ``checkpoint.json``.

The JSON sidecar carries everything needed to rebuild and judge the run: the training config, the shard
schema name and version and the pipeline hash of the training data, the step and epoch, the latest metrics,
and the sha256 of the weights file. The weights file holds only the model and optimizer state dicts
(tensors and plain numbers), so loading never unpickles arbitrary objects. A checkpoint trained on another
schema major version is refused with :class:`~goalnet_data.errors.SchemaVersionError`.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path
from typing import Any

import torch

from goalnet_data.errors import GoalnetError
from goalnet_data.shards import schema as S
from goalnet_model import __version__
from goalnet_model.config import TrainConfig

CHECKPOINT_FORMAT = "goalnet-checkpoint"
CHECKPOINT_VERSION = 1
WEIGHTS_NAME = "checkpoint.pt"
SIDECAR_NAME = "checkpoint.json"


class CheckpointError(GoalnetError):
    """A checkpoint is missing, malformed or does not match its weights."""


@dataclasses.dataclass(frozen=True)
class CheckpointMeta:
    """The sidecar of a checkpoint.

    Attributes:
        config: the training config.
        schema_name: shard schema the model was trained on.
        schema_version: its version.
        pipeline_hash: the training dataset's pipeline config hash.
        dataset: where the training data was read from.
        step: optimizer steps done.
        epoch: epochs completed.
        metrics: latest validation metrics (and training loss).
        code_version: goalnet version that wrote it.
    """

    config: TrainConfig
    schema_name: str
    schema_version: str
    pipeline_hash: str
    dataset: str
    step: int
    epoch: int
    metrics: dict[str, Any]
    code_version: str = __version__

    def to_dict(self, weights_sha256: str) -> dict[str, Any]:
        """JSON-ready dict."""
        return {
            "format": CHECKPOINT_FORMAT,
            "checkpoint_version": CHECKPOINT_VERSION,
            "config": self.config.to_dict(),
            "schema": {"name": self.schema_name, "version": self.schema_version},
            "pipeline_hash": self.pipeline_hash,
            "dataset": self.dataset,
            "step": self.step,
            "epoch": self.epoch,
            "metrics": self.metrics,
            "code_version": self.code_version,
            "weights": {"file": WEIGHTS_NAME, "sha256": weights_sha256},
        }


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return "sha256:" + h.hexdigest()


def _atomic_write_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def save_checkpoint(run_dir: Path, meta: CheckpointMeta, state: dict[str, Any]) -> None:
    """Write weights then the sidecar (each atomically; the sidecar names the weights' sha256).

    Args:
        run_dir: the run directory.
        meta: sidecar content.
        state: tensors-only state (``{"model": state_dict, "optimizer": state_dict}``).
    """
    run_dir.mkdir(parents=True, exist_ok=True)
    weights = run_dir / WEIGHTS_NAME
    tmp = weights.with_name(weights.name + ".tmp")
    torch.save(state, tmp)
    os.replace(tmp, weights)
    body = json.dumps(meta.to_dict(_sha256(weights)), indent=2, sort_keys=True)
    _atomic_write_bytes(run_dir / SIDECAR_NAME, body.encode())


def _run_dir(path: Path) -> Path:
    return path.parent if path.suffix in (".json", ".pt") else path


def read_meta(path: Path) -> tuple[CheckpointMeta, dict[str, Any]]:
    """Parse and check a checkpoint's sidecar (``path``: the run directory or either file).

    Raises:
        CheckpointError: missing or malformed sidecar.
        SchemaVersionError: trained on another schema name or major version than this code reads.
    """
    sidecar = _run_dir(path) / SIDECAR_NAME
    if not sidecar.is_file():
        raise CheckpointError(f"{sidecar}: no checkpoint sidecar")
    try:
        raw: dict[str, Any] = json.loads(sidecar.read_text())
    except (ValueError, RecursionError) as exc:
        raise CheckpointError(f"{sidecar}: not valid JSON: {str(exc)[:120]}") from None
    if not isinstance(raw, dict):
        raise CheckpointError(f"{sidecar}: not a {CHECKPOINT_FORMAT} sidecar (not a JSON object)")
    if raw.get("format") != CHECKPOINT_FORMAT or raw.get("checkpoint_version") != CHECKPOINT_VERSION:
        raise CheckpointError(
            f"{sidecar}: not a {CHECKPOINT_FORMAT} v{CHECKPOINT_VERSION} sidecar "
            f"(format {raw.get('format')!r}, version {raw.get('checkpoint_version')!r})"
        )
    schema = raw.get("schema", {})
    if not isinstance(schema, dict):
        raise CheckpointError(f"{sidecar}: field schema: expected an object")
    S.check_version(str(schema.get("name")), str(schema.get("version")), f"{sidecar} (checkpoint)")
    try:
        meta = CheckpointMeta(
            config=TrainConfig.from_dict(raw["config"]),
            schema_name=str(schema["name"]),
            schema_version=str(schema["version"]),
            pipeline_hash=str(raw["pipeline_hash"]),
            dataset=str(raw["dataset"]),
            step=int(raw["step"]),
            epoch=int(raw["epoch"]),
            metrics=dict(raw["metrics"]),
            code_version=str(raw.get("code_version", "")),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{sidecar}: bad or missing field: {exc}") from None
    return meta, raw


def load_checkpoint(path: Path, map_location: str | torch.device = "cpu") -> tuple[CheckpointMeta, dict[str, Any]]:
    """Read a checkpoint: the checked sidecar and the tensors-only state (``weights_only=True``).

    Raises:
        CheckpointError: missing files, or weights that do not match the sidecar's sha256.
        SchemaVersionError: see :func:`read_meta`.
    """
    meta, raw = read_meta(path)
    weights = _run_dir(path) / WEIGHTS_NAME
    if not weights.is_file():
        raise CheckpointError(f"{weights}: missing (the sidecar names it)")
    weights_entry = raw.get("weights")
    want = weights_entry.get("sha256") if isinstance(weights_entry, dict) else None
    got = _sha256(weights)
    if want != got:
        raise CheckpointError(f"{weights}: sha256 {got} does not match the sidecar's {want}")
    try:
        state: dict[str, Any] = torch.load(weights, map_location=map_location, weights_only=True)
    except Exception as exc:
        first = str(exc).strip().splitlines()[0][:160] if str(exc).strip() else type(exc).__name__
        raise CheckpointError(
            f"{weights}: refused: not a tensors-only checkpoint (weights-only load failed: {first})"
        ) from None
    if not isinstance(state, dict):
        raise CheckpointError(f"{weights}: refused: holds a {type(state).__name__}, not a dict of state dicts")
    return meta, state
