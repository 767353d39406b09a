r"""The paper's experiment set on two synthetic cities, from one TOML file (``pipelines/experiment_*.toml``).

Steps: generate City 1 and City 2 with ``goalnet-data synth``, build their shards with ``goalnet-data build``
(City 1: the ``train`` and ``val`` scene splits; City 2: every scene) and the real evaluation sets that are
present (:mod:`goalnet_model.experiment_real`); train every model, ablation included, with every seed on City 1
(``[run] jobs`` runs at once, each in its own process on ``threads`` torch threads); evaluate each on City 1's
test split, all of City 2 and the real sets; write Tables 1-6, the synthetic -> real table, the claims table
(mean +- std over seeds; a claim holds only when its gap exceeds the seed spread), Fig. 4 as PNGs and the exact
config to ``<results>/<name>.md`` (:mod:`goalnet_model.experiment_report`; metrics as JSON beside it). Work
already done in ``--work`` (a dataset with a manifest, a finished run, an evaluated job) is reused.

Usage::

    python -m goalnet_model.experiment pipelines/experiment_cities.toml --work DIR --results results \\
        [--scale 0.25] [--epochs N] [--seeds N]
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import subprocess
import sys
import time
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from goalnet_data.cli import Parser
from goalnet_data.shards.manifest import MANIFEST_NAME
from goalnet_model.checkpoint import load_checkpoint
from goalnet_model.config import ModelConfig, ModelKind, TrainConfig
from goalnet_model.experiment_real import build_real, evaluate_with_arrays, real_sets
from goalnet_model.loader import Selection, ShardStream
from goalnet_model.models import build_model
from goalnet_model.train import train

log = logging.getLogger(__name__)

_SECTIONS = ("data", "train", "model", "run")
_VARIANTS: dict[str, dict[str, Any]] = {
    "no-path-rasters": {"path_rasters": False},
    "no-rollout-edges": {"rollout_edges": False},
    "actor-frame": {"path_frame": False},
}
MIN_CITY1_SCENES = 7  # one full train/train/train/train/train/train_val/val cycle of the synthetic splits
MIN_CITY2_SCENES = 2


@dataclasses.dataclass(frozen=True)
class Experiment:
    """A parsed experiment file (see ``pipelines/experiment_cities.toml`` for every key).

    Attributes:
        name: results file stem.
        data: the ``[data]`` table, scene counts scaled.
        train: training config shared by every model (its seed is replaced per run).
        models: the models of Tables 1, 2, 4-6.
        ablations: GoalNet variants of Table 3 (the first entry of ``ablation_base`` plus each switch).
        seeds: training seeds; every model is trained once per seed.
        threads: torch threads per job.
        jobs: training jobs run at once.
        raw_text: the TOML as written.
        base_dir: directory relative data paths are resolved against (the repository root).
    """

    name: str
    data: dict[str, Any]
    train: TrainConfig
    models: tuple[ModelConfig, ...]
    ablations: tuple[ModelConfig, ...]
    seeds: tuple[int, ...]
    threads: int
    jobs: int
    raw_text: str
    base_dir: Path


def parse_model_name(name: str, base: ModelConfig) -> ModelConfig:
    """``goalnet-1t`` / ``goalnet-2t`` / a :class:`ModelKind` value, optionally ``/<variant>`` -> the model config.

    Variants: ``no-path-rasters``, ``no-rollout-edges``, ``actor-frame`` (GoalNet, Table 3) and ``no-map``
    (a BEV baseline on the goal-path-only raster).

    Raises:
        ValueError: unknown model or variant.
    """
    model, _, variant = name.partition("/")
    if model.startswith("goalnet-") and model.endswith("t"):
        cfg = dataclasses.replace(base, kind=ModelKind.GOALNET, temporal_modes=int(model[len("goalnet-") : -1]))
    else:
        cfg = dataclasses.replace(base, kind=ModelKind(model))
    if not variant:
        return cfg
    if variant in _VARIANTS and cfg.kind is ModelKind.GOALNET:
        return dataclasses.replace(cfg, **_VARIANTS[variant])
    if variant == "no-map" and cfg.kind.uses_bev:
        return dataclasses.replace(cfg, bev=dataclasses.replace(cfg.bev, map_context=False))
    raise ValueError(f"model {name!r}: unknown variant {variant!r} for {cfg.kind.value}")


def model_label(cfg: ModelConfig) -> str:
    """How the tables name a model: its display name, `` (no map)`` for a baseline on the goal-path raster."""
    return cfg.display_name + ("" if not cfg.kind.uses_bev or cfg.bev.map_context else " (no map)")


def run_name(cfg: ModelConfig) -> str:
    """A file-system friendly :func:`model_label`."""
    name = model_label(cfg)
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name.replace("+", "plus"))


def load_experiment(path: Path, scale: float = 1.0, epochs: int | None = None, seeds: int | None = None) -> Experiment:
    """Read an experiment TOML; ``scale`` multiplies the scene counts, ``epochs`` / ``seeds`` override them.

    Raises:
        ValueError: unknown sections or keys, or bad values.
    """
    text = path.read_text()
    raw = tomllib.loads(text)
    unknown = set(raw) - {"name", *_SECTIONS}
    if unknown:
        raise ValueError(f"{path}: unknown sections {sorted(unknown)}")
    if not scale > 0:
        raise ValueError(f"scale must be > 0, got {scale}")
    data = dict(raw.get("data", {}))
    data["city1_scenes"] = max(MIN_CITY1_SCENES, round(int(data["city1_scenes"]) * scale))
    data["city2_scenes"] = max(MIN_CITY2_SCENES, round(int(data["city2_scenes"]) * scale))
    model_base = ModelConfig(**raw.get("model", {}))
    train_cfg = TrainConfig(model=model_base, **raw.get("train", {}))
    if epochs is not None:
        train_cfg = dataclasses.replace(train_cfg, epochs=epochs)
    run = dict(raw.get("run", {}))
    known = {"threads", "jobs", "seeds", "models", "ablation_base", "ablations"}
    if set(run) - known:
        raise ValueError(f"{path}: [run] unknown keys {sorted(set(run) - known)}")
    models = tuple(parse_model_name(m, model_base) for m in run.get("models", ["goalnet-1t"]))
    base_name = str(run.get("ablation_base", "goalnet-2t"))
    ablations = tuple(parse_model_name(f"{base_name}/{v}", model_base) for v in run.get("ablations", []))
    seed_list = tuple(int(s) for s in run.get("seeds", [train_cfg.seed]))
    if seeds is not None:
        seed_list = tuple(range(seeds))
    if not seed_list:
        raise ValueError(f"{path}: [run] seeds is empty")
    return Experiment(
        name=str(raw.get("name", path.stem)),
        data=data,
        train=train_cfg,
        models=models,
        ablations=ablations,
        seeds=seed_list,
        threads=int(run.get("threads", 1)),
        jobs=max(1, int(run.get("jobs", 1))),
        raw_text=text,
        base_dir=path.resolve().parent.parent,
    )


def _cli(*args: str) -> None:
    cmd = [sys.executable, "-m", "goalnet_data.cli", *args]
    log.info("$ %s", " ".join(cmd[2:]))
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)


def prepare_data(exp: Experiment, work: Path) -> dict[str, Path]:
    """Generate both cities and build their shards and the present real sets (reusing what exists)."""
    d = exp.data
    out: dict[str, Path] = {}
    pipeline = str(d.get("pipeline", "goalnet-paper"))
    for city, style, scenes, seed in (
        ("city1", d["city1"], d["city1_scenes"], int(d["seed"])),
        ("city2", d["city2"], d["city2_scenes"], int(d["seed"]) + 1),
    ):
        root = work / f"{city}-{style}-{scenes}"
        if not (root / "synth_stats.json").exists():
            _cli("synth", "--format", "nuscenes", "--out", str(root), "--city", style, "--scenes", str(scenes),
                 "--seed", str(seed), "--overwrite")  # fmt: skip
        version = json.loads((root / "synth_stats.json").read_text())["version"]
        splits = {"train": "train", "test": "val"} if city == "city1" else {"test": None}
        for role, split in splits.items():
            ds = work / f"{city}-{scenes}-{role}"
            if not (ds / MANIFEST_NAME).exists():
                args = ["build", "--source", "nuscenes", "--dataroot", str(root), "--version", version]
                args += ["--out", str(ds), "--pipeline", pipeline, "--quiet", "--overwrite"]
                _cli(*args, *(["--split", split] if split else []))
            out[f"{city}-{role}"] = ds
    for real in real_sets(d, exp.base_dir):
        built = build_real(real, work, pipeline)
        if built is not None:
            out[f"real-{real.key}"] = built
    return out


# --- one training + evaluation job, in its own process ---------------------------------------------------------


def run_job(spec: dict[str, Any]) -> dict[str, Any]:
    """Train one (model, seed) on City 1 (reusing a finished run of the same config) and evaluate it everywhere."""
    torch.set_num_threads(int(spec.get("threads", 1)))
    cfg = TrainConfig.from_dict(spec["train"])
    run = Path(spec["run"])
    data = {k: Path(v) for k, v in spec["data"].items()}
    t0 = time.perf_counter()
    done = False
    if (run / "checkpoint.json").exists():
        old = load_checkpoint(run)[0]
        built = dataclasses.replace(old.config.model, num_anchors=cfg.model.num_anchors)  # CoverNet's set size
        done = old.epoch >= cfg.epochs and dataclasses.replace(old.config, model=built) == cfg
    if not done:
        train(str(data["city1-train"]), run, cfg, device_name="cpu", overwrite=True, progress=False)
    train_s = time.perf_counter() - t0
    meta, state = load_checkpoint(run)
    model = build_model(meta.config.model)
    if state.get("model"):
        model.load_state_dict(state["model"])
    bev = meta.config.model.bev if meta.config.model.kind.uses_bev else None
    device = torch.device("cpu")
    entry: dict[str, Any] = {"train_s": round(train_s, 1), "train_metrics": meta.metrics, "run": str(run)}
    entry["modes"] = int(meta.config.model.num_anchors) if meta.config.model.kind is ModelKind.COVERNET else None
    for key, path in data.items():
        if key == "city1-train":
            continue
        stream = ShardStream(str(path), 256, Selection.EVAL, bev=bev)
        summary, per_actor = evaluate_with_arrays(model, stream, device)
        entry[key.replace("-test", "")] = summary
        if key.startswith("real-") or key == "city1-test":
            entry[f"{key.replace('-test', '')}_actors"] = per_actor
    return entry


def _job_main(spec_path: Path) -> int:
    spec = json.loads(spec_path.read_text())
    result = run_job(spec)
    out = Path(spec["out"])
    tmp = out.with_name(out.name + ".tmp")
    tmp.write_text(json.dumps(result, sort_keys=True))
    os.replace(tmp, out)
    return 0


def run_models(exp: Experiment, data: dict[str, Path], work: Path) -> dict[str, dict[int, dict[str, Any]]]:
    """Every (model, seed) job, ``exp.jobs`` at once; returns ``{display name: {seed: result}}``."""
    specs: list[tuple[str, int, Path, dict[str, Any]]] = []
    for model_cfg in (*exp.models, *exp.ablations):
        for seed in exp.seeds:
            name = run_name(model_cfg)
            cfg = dataclasses.replace(exp.train, model=model_cfg, seed=seed)
            job_dir = work / "runs" / f"{name}-seed{seed}"
            job_dir.mkdir(parents=True, exist_ok=True)
            spec = {
                "train": cfg.to_dict(),
                "run": str(job_dir / "run"),
                "data": {k: str(v) for k, v in data.items()},
                "threads": exp.threads,
                "out": str(job_dir / "result.json"),
                "config_key": json.dumps(cfg.to_dict(), sort_keys=True) + json.dumps(sorted(data)),
            }
            specs.append((model_label(model_cfg), seed, job_dir, spec))
    running: list[tuple[subprocess.Popen[bytes], str, int, Path]] = []
    pending = []
    for display, seed, job_dir, spec in specs:
        result = job_dir / "result.json"
        spec_file = job_dir / "job.json"
        same = spec_file.exists() and json.loads(spec_file.read_text()).get("config_key") == spec["config_key"]
        if result.exists() and same:
            continue
        result.unlink(missing_ok=True)  # ours: a stale result of another config
        spec_file.write_text(json.dumps(spec, sort_keys=True))
        pending.append((display, seed, job_dir, spec_file))
    t0 = time.perf_counter()
    while pending or running:
        while pending and len(running) < exp.jobs:
            display, seed, job_dir, spec_file = pending.pop(0)
            cmd = [sys.executable, "-m", "goalnet_model.experiment", "--job", str(spec_file)]
            log.info("start %s seed %d", display, seed)
            with (job_dir / "job.log").open("wb") as fh:
                running.append((subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT), display, seed, job_dir))
        time.sleep(0.5)
        for item in list(running):
            proc, display, seed, job_dir = item
            if proc.poll() is None:
                continue
            running.remove(item)
            if proc.returncode != 0:
                for other in running:
                    other[0].terminate()
                raise RuntimeError(f"{display} seed {seed} failed (exit {proc.returncode}): see {job_dir / 'job.log'}")
            log.info("done %s seed %d (%.0f s into training)", display, seed, time.perf_counter() - t0)
    out: dict[str, dict[int, dict[str, Any]]] = {}
    for display, seed, job_dir, _ in specs:
        out.setdefault(display, {})[seed] = json.loads((job_dir / "result.json").read_text())
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Run an experiment file end to end (or, with ``--job``, one training job of it)."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    if args_list[:1] == ["--job"]:
        logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
        return _job_main(Path(args_list[1]))
    from goalnet_model.experiment_report import write_report  # the report layer imports this module

    p = Parser(prog="python -m goalnet_model.experiment", description=__doc__)
    p.add_argument("config", type=Path, help="pipelines/experiment_*.toml")
    p.add_argument("--work", type=Path, required=True, help="where datasets and runs go (reused when present)")
    p.add_argument("--results", type=Path, default=Path("results"), help="where the Markdown tables go")
    p.add_argument("--scale", type=float, default=1.0, help="multiply the scene counts (e.g. 0.25 for a smoke run)")
    p.add_argument("--epochs", type=int, default=None, help="override [train] epochs (smoke runs)")
    p.add_argument("--seeds", type=int, default=None, help="use seeds 0..N-1 instead of [run] seeds")
    p.add_argument("--name", default=None, help="results file stem (default: the experiment's name)")
    args = p.parse_args(args_list)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    exp = load_experiment(args.config, args.scale, args.epochs, args.seeds)
    if args.name:
        exp = dataclasses.replace(exp, name=args.name)
    t0 = time.perf_counter()
    data = prepare_data(exp, args.work)
    data_s = time.perf_counter() - t0
    log.info("data ready in %.0f s", data_s)
    results = run_models(exp, data, args.work)
    timing = {"data_s": round(data_s, 1), "total_s": round(time.perf_counter() - t0, 1)}
    write_report(exp, data, results, args.results, args_list, timing)
    log.info("done in %.0f s: %s", time.perf_counter() - t0, args.results / f"{exp.name}.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
