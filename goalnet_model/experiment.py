"""The paper's experiment on two synthetic cities, from one TOML file (``pipelines/experiment_*.toml``).

Steps: generate City 1 and City 2 with ``goalnet-data synth``, build their shards with ``goalnet-data build``
(City 1: the ``train`` and ``val`` scene splits; City 2: every scene), train every model on City 1, evaluate on
City 1's test split and on all of City 2, and write Markdown tables in the layout of the paper's Tables 1, 2,
4, 5 and 6 plus the exact config to ``<results>/<name>.md`` (metrics as JSON beside it). Work already done in
``--work`` (a dataset with a manifest, a finished run) is reused.

Usage::

    python -m goalnet_model.experiment pipelines/experiment_cities.toml --work DIR --results results [--scale N]
"""

from __future__ import annotations

import dataclasses
import json
import logging
import platform
import subprocess
import sys
import time
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from goalnet_data.cli import Parser
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.shards.manifest import MANIFEST_NAME
from goalnet_model import __version__
from goalnet_model.checkpoint import load_checkpoint
from goalnet_model.config import ModelConfig, ModelKind, TrainConfig
from goalnet_model.evaluate import evaluate
from goalnet_model.loader import Selection, ShardStream
from goalnet_model.metrics import EXTRA_COLUMNS, TABLE_COLUMNS, markdown_table
from goalnet_model.models import build_model
from goalnet_model.train import train

log = logging.getLogger(__name__)

_SECTIONS = ("data", "train", "model", "run")


@dataclasses.dataclass(frozen=True)
class Experiment:
    """A parsed experiment file (see ``pipelines/experiment_cities.toml`` for every key)."""

    name: str
    data: dict[str, Any]
    train: TrainConfig
    models: tuple[ModelConfig, ...]
    threads: int
    raw_text: str


def parse_model_name(name: str, base: ModelConfig) -> ModelConfig:
    """``goalnet-1t`` / ``goalnet-2t`` / a :class:`ModelKind` value -> the model config."""
    if name.startswith("goalnet-") and name.endswith("t"):
        return dataclasses.replace(base, kind=ModelKind.GOALNET, temporal_modes=int(name[len("goalnet-") : -1]))
    return dataclasses.replace(base, kind=ModelKind(name))


def load_experiment(path: Path, scale: int = 1) -> Experiment:
    """Read an experiment TOML; ``scale`` multiplies the scene counts.

    Raises:
        ValueError: unknown sections or keys, or bad values.
    """
    text = path.read_text()
    raw = tomllib.loads(text)
    unknown = set(raw) - {"name", *_SECTIONS}
    if unknown:
        raise ValueError(f"{path}: unknown sections {sorted(unknown)}")
    data = dict(raw.get("data", {}))
    for key in ("city1_scenes", "city2_scenes"):
        data[key] = int(data[key]) * scale
    model_base = ModelConfig(**raw.get("model", {}))
    train_cfg = TrainConfig(model=model_base, **raw.get("train", {}))
    run = raw.get("run", {})
    models = tuple(parse_model_name(m, model_base) for m in run.get("models", ["goalnet-1t"]))
    return Experiment(str(raw.get("name", path.stem)), data, train_cfg, models, int(run.get("threads", 0)), text)


def _cli(*args: str) -> None:
    cmd = [sys.executable, "-m", "goalnet_data.cli", *args]
    log.info("$ %s", " ".join(cmd[2:]))
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)


def prepare_data(exp: Experiment, work: Path) -> dict[str, Path]:
    """Generate both cities and build their shards (skipping what exists); returns dataset directories."""
    d = exp.data
    out: dict[str, Path] = {}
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
            ds = work / f"{city}-{role}"
            if not (ds / MANIFEST_NAME).exists():
                args = [
                    "build",
                    "--source",
                    "nuscenes",
                    "--dataroot",
                    str(root),
                    "--version",
                    version,
                    "--out",
                    str(ds),
                ]
                args += ["--pipeline", str(d.get("pipeline", "goalnet-paper")), "--quiet", "--overwrite"]
                _cli(*args, *(["--split", split] if split else []))
            out[f"{city}-{role}"] = ds
    return out


def dataset_summary(path: Path) -> dict[str, Any]:
    """Row counts and goal statistics from a manifest."""
    m = open_dataset(str(path)).manifest
    st = m.statistics
    return {
        "rows": m.rows,
        "scenes": len(m.scene_ids),
        "train_eligible": m.train_eligible_rows,
        "eval_eligible": m.eval_eligible_rows,
        "goals_per_actor": f"{st.get('goals_per_actor_mean', 0):.2f} +- {st.get('goals_per_actor_std', 0):.2f}",
        "pipeline_hash": m.pipeline.hash,
        "dataset_id": m.dataset_id,
    }


def run_models(exp: Experiment, data: dict[str, Path], work: Path) -> dict[str, Any]:
    """Train each model on City 1 (reusing finished runs) and evaluate it on both cities' test sets."""
    results: dict[str, Any] = {}
    device = torch.device("cpu")
    for model_cfg in exp.models:
        name = model_cfg.display_name
        run = work / "runs" / name.replace(" ", "_").replace("+", "plus")
        cfg = dataclasses.replace(exp.train, model=model_cfg)
        t0 = time.perf_counter()
        done = False
        if (run / "checkpoint.json").exists():  # reuse a finished run of exactly this config
            old = load_checkpoint(run)[0]
            built = dataclasses.replace(old.config.model, num_anchors=cfg.model.num_anchors)  # CoverNet's set size
            done = old.epoch >= cfg.epochs and dataclasses.replace(old.config, model=built) == cfg
        if not done:
            metrics = train(str(data["city1-train"]), run, cfg, device_name="cpu", overwrite=True, progress=False)
            log.info("%s trained in %.0f s: %s", name, time.perf_counter() - t0, metrics.get("train_samples_per_s"))
        train_s = time.perf_counter() - t0
        meta, state = load_checkpoint(run)
        model = build_model(meta.config.model)
        if state.get("model"):
            model.load_state_dict(state["model"])
        bev = meta.config.model.bev if meta.config.model.kind.uses_bev else None
        entry: dict[str, Any] = {"train_s": round(train_s, 1), "train_metrics": meta.metrics, "run": str(run)}
        for city in ("city1", "city2"):
            stream = ShardStream(str(data[f"{city}-test"]), 256, Selection.EVAL, bev=bev)
            entry[city] = evaluate(model, stream, device)
        results[name] = entry
        log.info("%s: City 1 min_1 ADE %.2f, City 2 %.2f", name, entry["city1"]["all"]["min1_ade"],
                 entry["city2"]["all"]["min1_ade"])  # fmt: skip
    return results


def _best(rows: dict[str, dict[str, Any]], key: str, names: Sequence[str]) -> str:
    return min(names, key=lambda n: float(rows[n].get(key, float("inf"))))


def write_report(
    exp: Experiment, data: dict[str, Path], results: dict[str, Any], out: Path, argv: Sequence[str]
) -> None:
    """The Markdown tables (paper layout) and the JSON metrics."""
    names = list(results)
    learned = [n for n in names if not n.startswith("Constant")]
    c1 = {n: results[n]["city1"]["all"] for n in names}
    c1_turn = {n: results[n]["city1"]["turning"] for n in names}
    c2 = {n: results[n]["city2"]["all"] for n in names}
    lines = [
        f"# {exp.name}: the paper's tables on two synthetic cities",
        "",
        f"Generated by `python -m goalnet_model.experiment {' '.join(argv)}` (goalnet {__version__}, torch "
        f"{torch.__version__}, Python {platform.python_version()}, {torch.get_num_threads()} torch thread(s), CPU).",
        "Models trained on City 1 only; errors in metres; evaluation rows exclude actors moving < 1 m in 6 s.",
        "",
        "## Data",
        "",
        "| dataset | scenes | rows | train-eligible | eval-eligible | goals per actor |",
        "|---|---:|---:|---:|---:|---|",
    ]
    for key, path in data.items():
        s = dataset_summary(path)
        lines.append(
            f"| {key} | {s['scenes']} | {s['rows']} | {s['train_eligible']} | {s['eval_eligible']} | "
            f"{s['goals_per_actor']} |"
        )
    lines += ["", "## Table 1: modes per actor (City 1 test)", "", "| Method | Number of modes |", "|---|---|"]
    for n in names:
        s = c1[n]
        lines.append(f"| {n} | {s['modes']:.2f} +- {s['modes_std']:.2f} |")
    lines += ["", f"## Table 2: City 1 test, all actors ({c1[names[0]]['count']} actors)", ""]
    lines.append(markdown_table([(n, c1[n]) for n in names], TABLE_COLUMNS))
    lines += ["", "Along/cross-track errors and nuScenes miss rates (MR_k: all top-k modes >= 2 m off somewhere):", ""]
    lines.append(markdown_table([(n, c1[n]) for n in names], EXTRA_COLUMNS))
    lines += ["", f"## Table 5: City 1 test, turning actors only ({c1_turn[names[0]].get('count')} actors)", ""]
    lines.append(markdown_table([(n, c1_turn[n]) for n in names], TABLE_COLUMNS))
    minstar = (("minstar_ade", "min_* ADE"), ("minstar_aate", "min_* AATE"), ("minstar_acte", "min_* ACTE"))
    lines += ["", "## Table 6: best-matching trajectory (min_*), City 1 test: all | turning", ""]
    lines.append(markdown_table([(n, c1[n]) for n in names], minstar))
    lines.append("")
    lines.append(markdown_table([(n, c1_turn[n]) for n in names], minstar))
    lines += ["", "## Table 4: inter-city generalization, min_1 ADE", ""]
    lines += ["| Method | City 1 (in distribution) | City 2 (out of distribution) |", "|---|---:|---:|"]
    for n in names:
        a, b = c1[n]["min1_ade"], c2[n]["min1_ade"]
        lines.append(f"| {n} | {a:.2f} | {b:.2f} ({(b - a) / a * 100:+.2f} %) |")
    lines += ["", f"City 2 test, all actors ({c2[names[0]]['count']} actors):", ""]
    lines.append(markdown_table([(n, c2[n]) for n in names], TABLE_COLUMNS))
    goalnets = [n for n in learned if n.startswith("GoalNet")]
    baselines = [n for n in learned if not n.startswith("GoalNet")]
    lines += ["", "## The paper's claims, as measured here", ""]
    if goalnets and baselines:
        for key, label in (("min1_ade", "min_1 ADE"), ("min1_fde", "min_1 FDE"), ("expected_ade", "E[ADE]")):
            lines.append(f"- best {label} (learned models): {_best(c1, key, learned)} (paper: GoalNet-1T)")
        for key, label in (("min3_ade", "min_3 ADE"), ("min5_ade", "min_5 ADE")):
            lines.append(f"- best {label} (learned models): {_best(c1, key, learned)} (paper: GoalNet-2T)")
        change = {n: (c2[n]["min1_ade"] - c1[n]["min1_ade"]) / c1[n]["min1_ade"] for n in learned}
        least = min(learned, key=lambda n: change[n])
        lines.append(f"- least City 1 -> City 2 degradation of min_1 ADE: {least} ({change[least] * 100:+.1f} %) "
                     "(paper: GoalNet)")  # fmt: skip
    lines += [
        "",
        "## Training",
        "",
        "| Method | train time, s | final train loss | samples/s |",
        "|---|---:|---:|---:|",
    ]
    for n in names:
        tm = results[n]["train_metrics"]
        loss = tm.get("train_loss")
        sps = tm.get("train_samples_per_s")
        lines.append(f"| {n} | {results[n]['train_s']:.0f} | {loss if loss is None else f'{loss:.3f}'} | {sps} |")
    resolved = {
        "data": exp.data,
        "train": exp.train.to_dict(),
        "models": [m.display_name for m in exp.models],
        "threads": exp.threads,
    }
    lines += ["", "## Config", "", "```toml", exp.raw_text.strip(), "```", "", "Resolved:", "", "```json"]
    lines += [json.dumps(resolved, indent=2, sort_keys=True), "```", ""]
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{exp.name}.md").write_text("\n".join(lines))
    (out / f"{exp.name}.json").write_text(
        json.dumps({"config": resolved, "results": results}, indent=2, sort_keys=True)
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Run an experiment file end to end."""
    args_list = list(sys.argv[1:] if argv is None else argv)
    p = Parser(prog="python -m goalnet_model.experiment", description=__doc__)
    p.add_argument("config", type=Path, help="pipelines/experiment_*.toml")
    p.add_argument("--work", type=Path, required=True, help="where datasets and runs go (reused when present)")
    p.add_argument("--results", type=Path, default=Path("results"), help="where the Markdown tables go")
    p.add_argument("--scale", type=int, default=1, help="multiply the scene counts")
    args = p.parse_args(args_list)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    exp = load_experiment(args.config, args.scale)
    if exp.threads:
        torch.set_num_threads(exp.threads)
    t0 = time.perf_counter()
    data = prepare_data(exp, args.work)
    log.info("data ready in %.0f s", time.perf_counter() - t0)
    results = run_models(exp, data, args.work)
    write_report(exp, data, results, args.results, args_list)
    log.info("done in %.0f s: %s", time.perf_counter() - t0, args.results / f"{exp.name}.md")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
