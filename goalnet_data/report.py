"""``goalnet-data report``: one self-contained HTML file describing a dataset (images embedded as base64 PNG).

Sections: the dataset (manifest: schema, pipeline, source), warnings from :mod:`goalnet_data.diagnostics` with
their likely cause, goals per actor (the paper's Table 1 figure and a histogram), speeds, categories, per-split
counts, the zero-goal share by cause and by scene, and a few rendered samples (:mod:`goalnet_data.render`).
Charts are drawn with opencv (no plotting dependency). Every value is HTML-escaped; the file is written
atomically.
"""

from __future__ import annotations

import base64
import dataclasses
import html
import itertools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from goalnet_data.diagnostics import Finding, diagnose_dataset, search_radius_of
from goalnet_data.render import draw_rows, encode_image, map_contexts
from goalnet_data.shards.dataset import ShardDataset

_STAT_COLUMNS = (
    "scene_id",
    "sample_id",
    "split",
    "category_name",
    "speed_mps",
    "num_goals",
    "is_parked",
    "has_full_future",
    "future_displacement_m",
    "label_valid",
)
_BAR_RGB = (31, 90, 200)


@dataclasses.dataclass(frozen=True)
class Report:
    """What :func:`write_report` wrote."""

    path: Path
    rows: int
    images: int
    warnings: tuple[Finding, ...]


def bar_chart(labels: Sequence[str], values: Sequence[float], title: str, x_label: str = "") -> bytes:
    """A PNG bar chart (opencv): one bar per label, the value written above it."""
    import cv2

    n = max(len(values), 1)
    bar_w = max(14, min(60, 640 // n))
    width, height, left, bottom, top = max(360, 70 + n * (bar_w + 6)), 300, 50, 60, 40
    img = np.full((height, width, 3), 255, np.uint8)
    vmax = max(max(values, default=0.0), 1e-9)
    cv2.putText(img, title, (10, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    base = height - bottom
    cv2.line(img, (left - 4, base), (width - 10, base), (0, 0, 0), 1)
    for i, (label, v) in enumerate(zip(labels, values, strict=True)):
        x0 = left + i * (bar_w + 6)
        h = round((base - top) * float(v) / vmax)
        cv2.rectangle(img, (x0, base - h), (x0 + bar_w, base), _BAR_RGB[::-1], -1)
        text = f"{v:.0f}" if float(v).is_integer() else f"{v:.2f}"
        cv2.putText(img, text, (x0, base - h - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.33, (0, 0, 0), 1, cv2.LINE_AA)
        short = label if len(label) <= 8 else label[:7] + "."
        cv2.putText(
            img, short, (x0, base + 14 + 12 * (i % 2)), cv2.FONT_HERSHEY_SIMPLEX, 0.33, (0, 0, 0), 1, cv2.LINE_AA
        )
    if x_label:
        cv2.putText(img, x_label, (left, height - 12), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
    return encode_image(img, "chart.png")


def _img(png: bytes, alt: str) -> str:
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{base64.b64encode(png).decode()}">'


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _pct(part: float, whole: float) -> str:
    return f"{100 * part / whole:.1f} %" if whole else "n/a"


def _read_columns(dataset: ShardDataset) -> pa.Table:
    """The statistics columns of every shard (each opened through ``open_shard`` first)."""
    parts: list[pa.Table] = []
    for index, info in enumerate(dataset.shards):
        names = dataset.open_shard(index).schema.names
        wanted = [c for c in _STAT_COLUMNS if c in names]
        options = pa.ipc.IpcReadOptions(included_fields=[names.index(c) for c in wanted])
        with dataset.location.filesystem.open_input_file(dataset.shard_path(info)) as fh:
            parts.append(pa.ipc.open_file(fh, options=options).read_all())
    return pa.concat_tables(parts) if parts else pa.table({c: [] for c in _STAT_COLUMNS})


def _pick_samples(dataset: ShardDataset, count: int) -> list[tuple[list[dict[str, Any]], list[Any] | None]]:
    """Up to ``count`` moving vehicles with the most goals, from different scenes where possible."""
    picked: list[tuple[list[dict[str, Any]], list[Any] | None]] = []
    seen: set[str] = set()
    for index in range(len(dataset.shards)):
        if len(picked) >= count:
            break
        table = dataset.read_shard(index)
        moving = pc.and_(pc.greater_equal(table.column("speed_mps"), 1.0), pc.greater(table.column("num_goals"), 0))
        cand = table.filter(moving)
        if cand.num_rows == 0:
            continue
        order = np.argsort(-np.asarray(cand.column("num_goals").to_numpy()), kind="stable")
        for i in order.tolist():
            scene = cand.column("scene_id")[i].as_py()
            if scene in seen:
                continue
            seen.add(scene)
            one = cand.slice(i, 1)
            picked.append((one.to_pylist(), map_contexts(one)))
            if len(picked) >= count:
                break
    return picked


_CSS = """
body{font-family:system-ui,sans-serif;margin:24px;max-width:1200px;color:#222}
h1{font-size:22px} h2{font-size:18px;margin-top:28px;border-bottom:1px solid #ccc}
table{border-collapse:collapse;margin:8px 0} td,th{border:1px solid #ccc;padding:3px 8px;font-size:13px}
th{background:#f0f0f0} .warn{background:#fff4e0;border-left:4px solid #e69500;padding:8px;margin:8px 0}
.ok{background:#eaf7ea;border-left:4px solid #3a3;padding:8px} img{max-width:100%;margin:4px;border:1px solid #ddd}
.grid{display:flex;flex-wrap:wrap;gap:8px} code{background:#f4f4f4;padding:1px 4px}
"""


def build_report_html(dataset: ShardDataset, title: str, samples: int = 4) -> tuple[str, int, list[Finding], int]:
    """The report as HTML text, with its image count, warnings and row count."""
    m = dataset.manifest.raw
    stats = {k: v for k, v in m.get("statistics", {}).items() if k != "counters"}
    cols = _read_columns(dataset)
    rows = cols.num_rows
    counts = diagnose_dataset(dataset)
    findings = counts.findings(search_radius_m=search_radius_of(dataset))
    summary = counts.summary()
    images = 0
    out: list[str] = []

    def image(png: bytes, alt: str) -> str:
        nonlocal images
        images += 1
        return _img(png, alt)

    esc = html.escape
    out.append(f"<h1>goalnet dataset report: {esc(title)}</h1>")
    out.append(
        _table(
            ["field", "value"],
            [
                ["schema", f"{m['schema'].get('name')} {m['schema'].get('version')}"],
                ["pipeline", f"{m['pipeline'].get('name')} {m['pipeline'].get('hash')}"],
                ["source", str(m.get("source"))[:300]],
                ["created", m.get("created_at", "")],
                ["code version", m.get("code_version", "")],
                ["rows / shards", f"{rows} / {len(dataset.shards)}"],
                ["skipped inputs", len(m.get("skipped", []))],
            ],
        )
    )
    out.append("<h2>Warnings</h2>")
    if findings:
        out.extend(f'<div class="warn"><b>{esc(f.message)}</b><br>Likely cause: {esc(f.cause)}</div>' for f in findings)
    else:
        out.append('<div class="ok">No suspicious pattern found.</div>')

    goals = np.asarray(cols.column("num_goals").to_numpy(zero_copy_only=False), dtype=np.int64)
    out.append("<h2>Goals per actor (Table 1)</h2>")
    out.append(
        _table(
            ["goals per actor (mean +- std)", "zero goals", "following a goal", "train eligible", "eval eligible"],
            [
                [
                    f"{stats.get('goals_per_actor_mean', 0):.2f} +- {stats.get('goals_per_actor_std', 0):.2f}",
                    f"{100 * stats.get('zero_goal_share', 0):.1f} %",
                    f"{100 * stats.get('followed_goal_share', 0):.1f} %",
                    stats.get("train_eligible_samples", ""),
                    stats.get("eval_eligible_samples", ""),
                ]
            ],
        )
    )
    if rows:
        top = int(min(goals.max(), 16))
        hist = [int((goals == k).sum()) for k in range(top)] + [int((goals >= top).sum())]
        out.append(
            image(
                bar_chart(
                    [str(k) for k in range(top)] + [f">={top}"], hist, "rows by number of goals", "goals per actor"
                ),
                "histogram of goals per actor",
            )
        )

    out.append("<h2>Speeds</h2>")
    speed = np.nan_to_num(np.asarray(cols.column("speed_mps").to_numpy(zero_copy_only=False), dtype=np.float64))
    if rows:
        edges = [0.0, 0.5, 1.0, 2.0, 5.0, 10.0, 15.0, 20.0, np.inf]
        labels = [f"{a:g}-{b:g}" if np.isfinite(b) else f">{a:g}" for a, b in itertools.pairwise(edges)]
        values = [int(((speed >= a) & (speed < b)).sum()) for a, b in itertools.pairwise(edges)]
        out.append(image(bar_chart(labels, values, "rows by speed", "speed, m/s"), "histogram of speeds"))
        out.append(
            _table(
                ["median speed", "standing (< 0.5 m/s)", "moving (>= 1 m/s)"],
                [
                    [
                        f"{np.median(speed):.2f} m/s",
                        _pct(int((speed < 0.5).sum()), rows),
                        _pct(int((speed >= 1.0).sum()), rows),
                    ]
                ],
            )
        )

    out.append("<h2>Categories</h2>")
    cats = cols.column("category_name").to_pylist()
    names = sorted(set(cats), key=lambda c: -cats.count(c))
    cat_rows = []
    for c in names:
        mask = np.array([x == c for x in cats])
        cat_rows.append(
            [c, int(mask.sum()), _pct(int(mask.sum()), rows), _pct(int((goals[mask] == 0).sum()), mask.sum())]
        )
    out.append(_table(["category", "rows", "share", "zero goals"], cat_rows))
    if names:
        out.append(image(bar_chart(names, [r[1] for r in cat_rows], "rows by category"), "rows by category"))

    out.append("<h2>Splits</h2>")
    splits = cols.column("split").to_pylist() if "split" in cols.column_names else ["?"] * rows
    full = np.asarray(cols.column("has_full_future").to_numpy(zero_copy_only=False), dtype=bool)
    parked = np.asarray(cols.column("is_parked").to_numpy(zero_copy_only=False), dtype=bool)
    label_ok = np.asarray(cols.column("label_valid").to_numpy(zero_copy_only=False), dtype=bool)
    disp = np.asarray(cols.column("future_displacement_m").to_numpy(zero_copy_only=False), dtype=np.float64)
    scene_ids = cols.column("scene_id").to_pylist()
    split_rows = []
    for s in sorted(set(splits)):
        mask = np.array([x == s for x in splits])
        train = mask & full & ~parked & label_ok
        split_rows.append(
            [
                s,
                len({scene_ids[i] for i in np.flatnonzero(mask)}),
                int(mask.sum()),
                int(train.sum()),
                int((train & (disp >= 1.0)).sum()),
                _pct(int((goals[mask] == 0).sum()), mask.sum()),
            ]
        )
    out.append(_table(["split", "scenes", "rows", "train eligible", "eval eligible", "zero goals"], split_rows))

    out.append("<h2>Zero goals by cause</h2>")
    zero = summary["zero_goal_rows"]
    out.append(
        _table(
            ["cause", "rows", "share of zero-goal rows", "share of all rows"],
            [[k, v, _pct(v, zero), _pct(v, rows)] for k, v in summary["zero_goal_by_cause"].items()],
        )
    )
    out.append(
        f"<p>{summary['parked_flagged_rows']} rows are flagged <code>is_parked</code>; goal search radius r = "
        f"{search_radius_of(dataset):g} m.</p>"
    )
    per_scene = sorted(summary["per_scene"].items(), key=lambda kv: -kv[1]["zero"])
    out.append(
        _table(
            ["scene", "vehicle rows", "zero goals", "moving vehicles", "moving with zero goals"],
            [
                [s, c["vehicles"], _pct(c["zero"], c["vehicles"]), c["moving"], _pct(c["moving_zero"], c["moving"])]
                for s, c in per_scene[:30]
            ],
        )
    )

    out.append("<h2>Samples</h2>")
    picked = _pick_samples(dataset, samples)
    if not picked:
        out.append("<p>No moving vehicle with goals to draw.</p>")
    grid = []
    for sample_rows, ctx in picked:
        png = encode_image(draw_rows(sample_rows, contexts=ctx, pixels_per_m=5.0), "sample.png")
        r = sample_rows[0]
        grid.append(image(png, f"scene {r['scene_id']} sample {r['sample_id']} actor {r['actor_id']}"))
    out.append('<div class="grid">' + "".join(grid) + "</div>")
    page = (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>goalnet report: {esc(title)}</title><style>{_CSS}</style></head><body>"
        + "\n".join(out)
        + "</body></html>\n"
    )
    return page, images, findings, rows


def write_report(dataset: ShardDataset, out: str | Path, title: str, samples: int = 4) -> Report:
    """Write the report for ``dataset`` to ``out`` (atomically)."""
    page, images, findings, rows = build_report_html(dataset, title, samples)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    try:
        tmp.write_text(page, encoding="utf-8")
        tmp.replace(out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return Report(out, rows, images, tuple(findings))
