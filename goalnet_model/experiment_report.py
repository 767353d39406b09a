"""The experiment's report: the paper's Tables 1-6, Fig. 4, synthetic -> real and the claims, mean +- std over seeds.

A claim *holds* only when the claimed model beats the best other model by more than the seed spread (the sum of
the two models' standard deviations over seeds); it is *reversed* when the other model wins by more than that,
and *within seed spread* otherwise.
"""

from __future__ import annotations

import json
import platform
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from goalnet_data.shards.dataset import open_dataset
from goalnet_model import __version__
from goalnet_model.experiment import Experiment, model_label, run_name
from goalnet_model.experiment_real import BOOTSTRAP_METRICS, bootstrap_ci, real_sets
from goalnet_model.figures import horizon_plot, write_png
from goalnet_model.metrics import EXTRA_COLUMNS, TABLE_COLUMNS

Results = dict[str, dict[int, dict[str, Any]]]
ABLATION_COLUMNS = (
    ("min1_aate", "min_1 AATE"), ("min1_acte", "min_1 ACTE"), ("min1_ade", "min_1 ADE"), ("min1_fde", "min_1 FDE"),
    ("min3_aate", "min_3 AATE"), ("min3_acte", "min_3 ACTE"), ("min3_ade", "min_3 ADE"), ("min3_fde", "min_3 FDE"),
)  # fmt: skip
MINSTAR_COLUMNS = (("minstar_ade", "min_* ADE"), ("minstar_aate", "min_* AATE"), ("minstar_acte", "min_* ACTE"))


def seed_values(runs: dict[int, dict[str, Any]], where: str, subset: str, key: str) -> list[float]:
    """One value per seed of ``runs[seed][where][subset][key]`` (seeds without it are skipped)."""
    out = []
    for entry in runs.values():
        v = entry.get(where, {}).get(subset, {}).get(key)
        if isinstance(v, int | float):
            out.append(float(v))
    return out


def mean_std(values: Sequence[float]) -> tuple[float, float] | None:
    """Mean and (population) standard deviation over seeds, or None without values."""
    if not values:
        return None
    a = np.asarray(values, dtype=np.float64)
    return float(a.mean()), float(a.std())


def cell(values: Sequence[float], digits: int = 2) -> str:
    """``m +- s`` (the std over seeds), ``---`` without values."""
    ms = mean_std(values)
    return "---" if ms is None else f"{ms[0]:.{digits}f} ± {ms[1]:.{digits}f}"


def table(results: Results, names: Sequence[str], where: str, subset: str, columns: Sequence[tuple[str, str]]) -> str:
    """A Markdown table: one row per model, mean +- std over seeds per column."""
    lines = ["| Method | " + " | ".join(h for _, h in columns) + " |", "|---|" + "---:|" * len(columns)]
    for n in names:
        cells = [cell(seed_values(results[n], where, subset, k)) for k, _ in columns]
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def change_values(runs: dict[int, dict[str, Any]], key: str = "min1_ade", to: str = "city2") -> list[float]:
    """Per seed: the relative change of ``key`` from City 1 to ``to``, percent."""
    out = []
    for entry in runs.values():
        a = entry.get("city1", {}).get("all", {}).get(key)
        b = entry.get(to, {}).get("all", {}).get(key)
        if isinstance(a, float) and isinstance(b, float) and a > 0:
            out.append((b - a) / a * 100.0)
    return out


def verdict(claimed: Sequence[float], other: Sequence[float]) -> tuple[str, float, float]:
    """(holds | reversed | within seed spread, gap = other - claimed, spread = std sum): lower is better."""
    a, b = mean_std(claimed), mean_std(other)
    if a is None or b is None:
        return "not measured", float("nan"), float("nan")
    gap, spread = b[0] - a[0], a[1] + b[1]
    if gap > spread:
        return "holds", gap, spread
    if gap < -spread:
        return "reversed", gap, spread
    return "within seed spread", gap, spread


def claim_row(label: str, claimed: str, pool: dict[str, list[float]], unit: str = "m") -> str:
    """One claims-table row: ``claimed`` against the best (lowest mean) other model of ``pool``."""
    others = {n: v for n, v in pool.items() if n != claimed and v}
    if claimed not in pool or not pool[claimed] or not others:
        return f"| {label} | {claimed} | --- | --- | not measured |"
    best = min(others, key=lambda n: float(np.mean(others[n])))
    word, gap, spread = verdict(pool[claimed], others[best])
    a, b = cell(pool[claimed]), cell(others[best])
    return f"| {label} | {claimed} {a} {unit} | {best} {b} {unit} | {gap:+.2f} (spread {spread:.2f}) | {word} |"


def _claims(results: Results, models: Sequence[str], ablations: Sequence[str]) -> list[str]:
    learned = [n for n in models if not n.startswith("Constant")]

    def p(where: str, subset: str, key: str, names: Sequence[str] = learned) -> dict[str, list[float]]:
        return {n: seed_values(results[n], where, subset, key) for n in names}

    rows = [
        "| claim (paper) | claimed model | best other model | gap (seed spread) | verdict |",
        "|---|---|---|---:|---|",
        claim_row("best min_1 ADE, City 1 (Table 2)", "GoalNet-1T", p("city1", "all", "min1_ade")),
        claim_row("best min_1 FDE, City 1 (Table 2)", "GoalNet-1T", p("city1", "all", "min1_fde")),
        claim_row("best E[ADE], City 1 (Table 2)", "GoalNet-1T", p("city1", "all", "expected_ade")),
        claim_row("best min_3 ADE, City 1 (Table 2)", "GoalNet-2T", p("city1", "all", "min3_ade")),
        claim_row("best min_5 ADE, City 1 (Table 2)", "GoalNet-2T", p("city1", "all", "min5_ade")),
        claim_row("best min_1 ADE on turning actors (Table 5)", "GoalNet-1T", p("city1", "turning", "min1_ade")),
        claim_row("best min_3 ADE on turning actors (Table 5)", "GoalNet-2T", p("city1", "turning", "min3_ade")),
        claim_row(
            "least City 1 -> City 2 change of min_1 ADE (Table 4)",
            "GoalNet-2T",
            {n: change_values(results[n]) for n in learned},
            unit="%",
        ),
        claim_row(
            "min_* ACTE: GoalNet-2T below MultiPath (Table 6)",
            "GoalNet-2T",
            {n: v for n, v in p("city1", "all", "minstar_acte").items() if n in ("GoalNet-2T", "MultiPath")},
        ),
    ]
    long_cte = {n: [float(e["city1"]["all"]["min3_cte_t"][-1]) for e in results[n].values()
                    if "min3_cte_t" in e.get("city1", {}).get("all", {})] for n in learned}  # fmt: skip
    rows.append(claim_row("best min_3 CTE at 6 s (Fig. 4)", "GoalNet-2T", long_cte))
    full = next((n for n in models if n == "GoalNet-2T"), None)
    for ab in ablations:
        if full is None:
            continue
        pair = {n: seed_values(results[n], "city1", "turning", "min1_ade") for n in (full, ab)}
        rows.append(claim_row(f"{ab.split('(')[1][:-1]} hurts min_1 ADE, turning (Table 3)", full, pair))
    return rows


def _dataset_rows(data: dict[str, Path], results: Results) -> list[str]:
    lines = [
        "| dataset | scenes | rows | train-eligible | eval-eligible | goals per actor | turning share (eval) |",
        "|---|---:|---:|---:|---:|---|---:|",
    ]
    any_run = next((e for runs in results.values() for e in runs.values()), {})
    for key, path in data.items():
        m = open_dataset(str(path)).manifest
        st = m.statistics
        scenes = len(m.scene_ids)
        where = key.replace("-test", "")
        ev = any_run.get(where, {})
        share = "---"
        if ev.get("all", {}).get("count"):
            share = f"{ev.get('turning', {}).get('count', 0) / ev['all']['count'] * 100:.1f} %"
        goals = f"{st.get('goals_per_actor_mean', 0):.2f} ± {st.get('goals_per_actor_std', 0):.2f}"
        lines.append(f"| {key} | {scenes} | {m.rows} | {m.train_eligible_rows} | "
                     f"{m.eval_eligible_rows} | {goals} | {share} |")  # fmt: skip
    return lines


def _real_rows(exp: Experiment, results: Results, models: Sequence[str], data: dict[str, Path]) -> list[str]:
    lines = [
        "| real set | same scenes as | Method | actors | min_1 ADE [95 % CI] | min_5 ADE [95 % CI] | "
        "E[ADE] [95 % CI] | min_1 ADE change from City 1 |",
        "|---|---|---|---:|---|---|---|---:|",
    ]
    sets = real_sets(exp.data, exp.base_dir)
    for real in sets:
        key = f"real-{real.key}"
        same = ", ".join(real.same_scenes) or "---"
        if key not in data:
            absent = f"absent (no input at `{real.path}`)"
            lines.append(f"| {real.label} | {same} | {absent} | --- | --- | --- | --- | --- |")
            continue
        for n in models:
            per_seed = [e.get(f"{key}_actors", {}) for e in results[n].values()]
            per_seed = [d for d in per_seed if d and d.get("min1_ade")]
            if not per_seed:
                lines.append(f"| {real.label} | {same} | {n} | 0 | --- | --- | --- | --- |")
                continue
            cells = []
            for metric in BOOTSTRAP_METRICS:
                actors = np.mean([np.asarray(d[metric]) for d in per_seed], axis=0)  # each actor, mean over seeds
                m, lo, hi = bootstrap_ci(actors)
                cells.append(f"{m:.2f} [{lo:.2f}, {hi:.2f}]")
            change = change_values(results[n], to=key)
            lines.append(f"| {real.label} | {same} | {n} | {len(per_seed[0]['min1_ade'])} | " + " | ".join(cells)
                         + f" | {cell(change, 1)} % |")  # fmt: skip
    overlap = [r for r in sets if r.same_scenes]
    if overlap:
        lines += ["", "Rows whose \"same scenes as\" is filled share recorded scenes with those sets: the MCAP logs "
                  "are converted copies of the AV2 and WOMD scenarios (plus CommonRoad logs), and nuScenes-mini's "
                  "prediction mini_val actors are among its all-scenes rows. Such rows are one piece of evidence, "
                  "not independent ones."]  # fmt: skip
    return lines


def _figures(exp: Experiment, results: Results, models: Sequence[str], out: Path) -> list[str]:
    learned = [n for n in models if any("min3_ate_t" in e.get("city1", {}).get("all", {}) for e in results[n].values())]
    written = []
    for key, label in (("min3_ate_t", "along-track"), ("min3_cte_t", "cross-track")):
        curves, spread = {}, {}
        for n in learned:
            per_seed = np.array([e["city1"]["all"][key] for e in results[n].values()], dtype=np.float64)
            curves[n], spread[n] = per_seed.mean(0).tolist(), per_seed.std(0).tolist()
        if not curves:
            continue
        img = horizon_plot(f"Fig. 4: min_3 {label} error, City 1 test (mean +- std over seeds)", curves, spread)
        name = f"{exp.name}-fig4-{key.split('_')[1]}.png"
        write_png(out / name, img)
        written.append(name)
    return written


def write_report(
    exp: Experiment,
    data: dict[str, Path],
    results: Results,
    out: Path,
    argv: Sequence[str],
    timing: dict[str, float] | None = None,
) -> None:
    """The Markdown report (paper layout, mean +- std over seeds), Fig. 4 PNGs and the JSON metrics."""
    models = [n for n in (model_label(m) for m in exp.models) if n in results]
    ablations = [m.display_name for m in exp.ablations if m.display_name in results]
    seeds = ", ".join(str(s) for s in exp.seeds)
    first = next(iter(results[models[0]].values()))
    lines = [
        f"# {exp.name}: the paper's tables on two synthetic cities",
        "",
        f"Generated by `python -m goalnet_model.experiment {' '.join(argv)}` (goalnet {__version__}, torch "
        f"{torch.__version__}, Python {platform.python_version()}, {exp.threads} torch thread(s) per job, "
        f"{exp.jobs} job(s) at once, CPU). Seeds: {seeds}; every cell is the mean ± std over seeds.",
        "Models trained on City 1 only; errors in metres; evaluation rows exclude actors moving < 1 m in 6 s.",
        "Output parameterisation, the same for every learned model: " + _parameterisation(exp),
        "E[ADE] keeps the 100 most probable modes, renormalised (the paper's rule for CoverNet).",
    ]
    if timing:
        lines.append(f"Wall time: {timing.get('total_s', 0):.0f} s (data {timing.get('data_s', 0):.0f} s).")
    lines += ["", "## Data", "", *_dataset_rows(data, results)]
    lines += ["", "## Table 1: modes per actor (City 1 test)", "", "| Method | Number of modes |", "|---|---|"]
    for n in models:
        s = first_entry(results[n]).get("city1", {}).get("all", {})
        lines.append(f"| {n} | {s.get('modes', float('nan')):.2f} ± {s.get('modes_std', float('nan')):.2f} |")
    count = first.get("city1", {}).get("all", {}).get("count")
    lines += ["", f"## Table 2: City 1 test, all actors ({count} actors)", ""]
    lines += [table(results, models, "city1", "all", TABLE_COLUMNS), ""]
    lines += ["Along/cross-track errors and nuScenes miss rates (MR_k: all top-k modes >= 2 m off somewhere):", ""]
    lines += [table(results, models, "city1", "all", EXTRA_COLUMNS)]
    if ablations:
        turn = first.get("city1", {}).get("turning", {}).get("count")
        lines += ["", f"## Table 3: GoalNet ablations, City 1 test, turning actors only ({turn} actors)", ""]
        full = [n for n in models if n == exp.ablations[0].display_name.split(" (")[0]]
        lines += [table(results, full + ablations, "city1", "turning", ABLATION_COLUMNS)]
    lines += ["", "## Table 4: inter-city generalization, min_1 ADE", ""]
    lines += ["| Method | City 1 (in distribution) | City 2 (out of distribution) | change |", "|---|---:|---:|---:|"]
    for n in models:
        a, b = seed_values(results[n], "city1", "all", "min1_ade"), seed_values(results[n], "city2", "all", "min1_ade")
        lines.append(f"| {n} | {cell(a)} | {cell(b)} | {cell(change_values(results[n]), 1)} % |")
    c2 = first.get("city2", {}).get("all", {}).get("count")
    lines += ["", f"City 2 test, all actors ({c2} actors):", "", table(results, models, "city2", "all", TABLE_COLUMNS)]
    turn = first.get("city1", {}).get("turning", {}).get("count")
    lines += ["", f"## Table 5: City 1 test, turning actors only ({turn} actors, App. D.1 rule)", ""]
    lines += [table(results, models, "city1", "turning", TABLE_COLUMNS)]
    lines += ["", "## Table 6: best-matching trajectory (min_*), City 1 test: all | turning", ""]
    lines += [table(results, models, "city1", "all", MINSTAR_COLUMNS), ""]
    lines += [table(results, models, "city1", "turning", MINSTAR_COLUMNS)]
    figs = _figures(exp, results, models, out)
    lines += ["", "## Fig. 4: min_3 along- and cross-track error per horizon (City 1 test)", ""]
    lines += [f"![{f}]({f})" for f in figs]
    lines += ["", "## Synthetic -> real: models trained on synthetic City 1, evaluated on real data", ""]
    lines += [
        "Per-actor metrics averaged over seeds; 95 % percentile bootstrap intervals over actors (2000 resamples).",
        "",
    ]
    lines += _real_rows(exp, results, models, data)
    lines += ["", "## The paper's claims, as measured here", ""]
    lines += [
        "A claim holds only when the gap to the best other model exceeds the seed spread (sum of the two stds).",
        "",
    ]
    lines += _claims(results, models, ablations)
    lines += ["", "## Training", "", "| Method | seeds | train time, s | final train loss | samples/s |"]
    lines += ["|---|---:|---:|---:|---:|"]
    for n in (*models, *ablations):
        runs = results[n]
        t = [float(e["train_s"]) for e in runs.values()]
        loss = [float(e["train_metrics"]["train_loss"]) for e in runs.values() if e["train_metrics"].get("train_loss")]
        sps = [float(e["train_metrics"]["train_samples_per_s"]) for e in runs.values()
               if e["train_metrics"].get("train_samples_per_s")]  # fmt: skip
        lines.append(f"| {n} | {len(runs)} | {cell(t, 0)} | {cell(loss, 3)} | {cell(sps, 0)} |")
    resolved = {
        "data": exp.data,
        "train": exp.train.to_dict(),
        "models": models,
        "ablations": ablations,
        "seeds": list(exp.seeds),
        "threads": exp.threads,
        "jobs": exp.jobs,
    }
    lines += ["", "## Config", "", "```toml", exp.raw_text.strip(), "```", "", "Resolved:", "", "```json"]
    lines += [json.dumps(resolved, indent=2, sort_keys=True, default=str), "```", ""]
    out.mkdir(parents=True, exist_ok=True)
    _atomic(out / f"{exp.name}.md", "\n".join(lines))
    slim = {n: {str(s): {k: v for k, v in e.items() if not k.endswith("_actors")} for s, e in r.items()}
            for n, r in results.items()}  # fmt: skip
    _atomic(out / f"{exp.name}.json", json.dumps({"config": resolved, "results": slim, "timing": timing or {}},
                                                 indent=1, sort_keys=True, default=str))  # fmt: skip


def _parameterisation(exp: Experiment) -> str:
    if exp.train.model.residual:
        text = (
            "offsets from the constant-velocity base (GoalNet: constant-speed lane following along each goal path; "
            "MTP: regressed offsets; MultiPath: anchors and offsets fitted to the offsets; CoverNet: a set "
            "covering the offsets) (`residual = true`)."
        )
    else:
        text = "trajectories regressed directly (`residual = false`)."
    return text + " The BEV baselines see the map context (App. B.2 input, `goalnet_model.config.BevChannel`)."


def first_entry(runs: dict[int, dict[str, Any]]) -> dict[str, Any]:
    """The run of the lowest seed."""
    return runs[min(runs)]


def _atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


__all__ = ["cell", "claim_row", "mean_std", "run_name", "seed_values", "verdict", "write_report"]
