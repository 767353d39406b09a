"""The realism report: per-feature summaries of several datasets, pairwise distances, CDF plots, Markdown + JSON.

:func:`compare_datasets` reads every dataset's evaluation rows (:mod:`.features`), summarises each feature,
and computes Wasserstein-1 and KS (:mod:`.distances`) for every pair of datasets and every feature.
:func:`write_report` writes ``report.json``, ``report.md`` and one ``cdf_<feature>.png`` per feature into a
directory (each file atomically; ``report.json`` last). With a ``reference`` dataset the issue's calibration
bands (:mod:`.bands`) are checked for every other dataset.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from goalnet_data.realism.bands import check, reference_statistics, scene_goal_range
from goalnet_data.realism.distances import ks_statistic, wasserstein1
from goalnet_data.realism.features import BINARY_FEATURES, FEATURES, FeatureSamples, dataset_features
from goalnet_data.realism.plot import cdf_png
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.shards.io import atomic_write_bytes, atomic_write_json

Array = NDArray[np.float64]

UNITS: dict[str, str] = {
    "speed_mps": "m/s",
    "long_accel_mps2": "m/s^2",
    "yaw_rate_rps": "rad/s",
    "displacement_6s_m": "m",
    "stopped": "share",
    "stop_duration_s": "s",
    "time_headway_s": "s",
    "turning": "share",
    "lane_change": "share",
    "num_goals": "goals",
    "follows_goal": "share",
}


@dataclasses.dataclass(frozen=True)
class LabelledFeatures:
    """A dataset's label, where it was read from, and its feature samples."""

    label: str
    uri: str
    features: FeatureSamples


def parse_dataset_arg(arg: str) -> tuple[str, str]:
    """``LABEL=PATH`` or ``PATH`` (label: the directory name) -> (label, path)."""
    if "=" in arg and "://" not in arg.split("=", 1)[0]:
        label, path = arg.split("=", 1)
        if not label or not path:
            raise ValueError(f"dataset argument {arg!r}: expected LABEL=PATH or PATH")
        return label, path
    name = Path(arg.rstrip("/")).name or arg
    return name, arg


def load(datasets: list[tuple[str, str]]) -> list[LabelledFeatures]:
    """Open and read every ``(label, uri)``; labels must be unique."""
    labels = [lab for lab, _ in datasets]
    if len(set(labels)) != len(labels):
        raise ValueError(f"dataset labels must be unique, got {labels}; name them with LABEL=PATH")
    return [LabelledFeatures(lab, uri, dataset_features(open_dataset(uri))) for lab, uri in datasets]


def _finite(x: float) -> float | None:
    return None if math.isnan(x) else round(x, 6)


def summarize(samples: Array) -> dict[str, Any]:
    """n, mean, std and the 10/50/90th percentiles of a sample (None where empty)."""
    if len(samples) == 0:
        return {"n": 0, "mean": None, "std": None, "p10": None, "median": None, "p90": None}
    q = np.quantile(samples, [0.1, 0.5, 0.9])
    return {
        "n": len(samples),
        "mean": _finite(float(samples.mean())),
        "std": _finite(float(samples.std())),
        "p10": _finite(float(q[0])),
        "median": _finite(float(q[1])),
        "p90": _finite(float(q[2])),
    }


def compare_datasets(
    data: list[LabelledFeatures], reference: str | None = None, goals_range: tuple[float, float] | None = None
) -> dict[str, Any]:
    """The report as JSON-ready data (see the module docstring).

    Args:
        data: the datasets' features.
        reference: label of the real reference for the calibration bands (None: no band check).
        goals_range: (low, high) mean goals per actor; default: the range of the reference's per-scene means
            (scenes with >= 50 evaluation rows; the reference's overall mean when no scene has that many).
    """
    by_label = {d.label: d for d in data}
    if reference is not None and reference not in by_label:
        raise ValueError(f"reference {reference!r} is not one of the datasets {sorted(by_label)}")
    datasets = {
        d.label: {
            "uri": d.uri,
            "rows": d.features.rows,
            "eval_rows": d.features.eval_rows,
            "features": {f: summarize(d.features.values[f]) for f in FEATURES},
        }
        for d in data
    }
    pairs = []
    for a, b in itertools.combinations(data, 2):
        dist = {}
        for f in FEATURES:
            x, y = a.features.values[f], b.features.values[f]
            dist[f] = {"w1": _finite(wasserstein1(x, y)), "ks": _finite(ks_statistic(x, y))}
        pairs.append({"a": a.label, "b": b.label, "distances": dist})
    out: dict[str, Any] = {
        "labels": [d.label for d in data],
        "features": list(FEATURES),
        "units": UNITS,
        "datasets": datasets,
        "pairs": pairs,
    }
    if reference is not None:
        ref_f = by_label[reference].features
        if goals_range is None:
            try:
                goals_range = scene_goal_range(ref_f.values["num_goals"], ref_f.eval_scene_ids)
            except ValueError:
                m = float(np.mean(ref_f.values["num_goals"])) if ref_f.eval_rows else float("nan")
                goals_range = (m, m)
        ref_stats = reference_statistics(ref_f.values)
        bands = {}
        for d in data:
            if d.label == reference:
                continue
            res = check(d.features.values, ref_stats, goals_range)
            bands[d.label] = [
                {"band": r.name, "value": _finite(r.value), "low": _finite(r.low), "high": _finite(r.high), "ok": r.ok}
                for r in res
            ]
        out["calibration"] = {
            "reference": reference,
            "reference_statistics": {k: _finite(v) for k, v in ref_stats.items()},
            "goals_range": list(goals_range),
            "bands": bands,
        }
    return out


def _fmt(x: float | None, share: bool = False) -> str:
    if x is None:
        return "n/a"
    return f"{100 * x:.1f} %" if share else f"{x:.3g}"


def markdown(report: dict[str, Any]) -> str:
    """The report as Markdown: a summary table per feature, pairwise distances, calibration bands."""
    labels = list(report["labels"])
    lines = ["# Realism report", "", "Evaluation rows (App. B.1): not parked, full 6 s future, moved >= 1 m. "
             "Feature definitions: `goalnet_data/realism/features.py`. W1: Wasserstein-1 in the feature's unit; "
             "KS: two-sample Kolmogorov-Smirnov statistic.", "",
             "| dataset | rows | eval rows |", "|---|---:|---:|"]
    lines += [f"| {lab} | {report['datasets'][lab]['rows']:,} | {report['datasets'][lab]['eval_rows']:,} |"
              for lab in labels]
    lines += ["", "## Per-feature distributions", ""]
    for f in report["features"]:
        share = f in BINARY_FEATURES
        lines += [f"### {f} ({report['units'][f]})", ""]
        if share:
            lines += ["| dataset | n | share |", "|---|---:|---:|"]
            lines += [f"| {lab} | {s['n']:,} | {_fmt(s['mean'], True)} |"
                      for lab in labels for s in [report["datasets"][lab]["features"][f]]]
        else:
            lines += ["| dataset | n | mean | p10 | median | p90 |", "|---|---:|---:|---:|---:|---:|"]
            lines += [f"| {lab} | {s['n']:,} | {_fmt(s['mean'])} | {_fmt(s['p10'])} | {_fmt(s['median'])} | "
                      f"{_fmt(s['p90'])} |" for lab in labels for s in [report["datasets"][lab]["features"][f]]]
        lines += ["", f"![{f}](cdf_{f}.png)", ""]
    lines += ["## Pairwise distances (W1 / KS)", "", "| feature | " + " | ".join(
        f"{p['a']} vs {p['b']}" for p in report["pairs"]) + " |", "|---|" + "---:|" * len(report["pairs"])]
    for f in report["features"]:
        cells = [f"{_fmt(p['distances'][f]['w1'])} / {_fmt(p['distances'][f]['ks'])}" for p in report["pairs"]]
        lines.append(f"| {f} | " + " | ".join(cells) + " |")
    cal = report.get("calibration")
    if cal:
        lines += ["", f"## Calibration bands against {cal['reference']}", "",
                  f"Goals per actor range: {cal['goals_range'][0]:.3g} .. {cal['goals_range'][1]:.3g}.", "",
                  "| dataset | band | value | allowed | inside |", "|---|---|---:|---|:---:|"]
        for lab, results in cal["bands"].items():
            for r in results:
                lines.append(f"| {lab} | {r['band']} | {_fmt(r['value'])} | {_fmt(r['low'])} .. {_fmt(r['high'])} | "
                             f"{'yes' if r['ok'] else 'NO'} |")
    return "\n".join(lines) + "\n"


def write_report(report: dict[str, Any], data: list[LabelledFeatures], out_dir: str | Path) -> list[Path]:
    """Write the plots, ``report.md`` and (last) ``report.json`` into ``out_dir``; returns the files written."""
    out = Path(out_dir)
    written = []
    for f in report["features"]:
        p = out / f"cdf_{f}.png"
        cdf_png(p, f, report["units"][f], [d.label for d in data], [d.features.values[f] for d in data])
        written.append(p)
    md = out / "report.md"
    atomic_write_bytes(md, markdown(report).encode())
    js = out / "report.json"
    atomic_write_json(js, report)
    return [*written, md, js]
