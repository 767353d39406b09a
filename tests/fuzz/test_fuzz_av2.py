"""Seeded mutation fuzzing of --source av2 (self-contained: builds its own small scenario).

Each case damages one file of a scenario folder (parquet bytes, parquet column values and types, map archive
structure and text) and runs the build's per-scene step (:func:`goalnet_data.pipeline.build._process`: load,
features, rows). Allowed: the scene builds, or it is refused with a one-line typed error that names the file.
Anything else (an untyped exception, a multi-line message, an error naming no file) fails the case, which is
replayable from its seed. A longer run: ``python tests/fuzz/test_fuzz_av2.py 5000``.
"""

from __future__ import annotations

import io
import json
import random
import sys
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from goalnet_data.pipeline import build as B
from goalnet_data.pipeline.config import PipelineConfig
from goalnet_data.sources.av2.build_source import Av2Source

CASES = 320
SID = "fz"
HOSTILE: tuple[Any, ...] = (
    None, -1, 0, 1, 2**31, 2**62, -(2**62), 1e308, -1e308, float("nan"), float("inf"), -0.0, "", "x", "1e3", True,
)  # fmt: skip


def clean_columns() -> dict[str, list[Any]]:
    cols: dict[str, list[Any]] = {k: [] for k in (
        "observed", "track_id", "object_type", "object_category", "timestep", "position_x", "position_y", "heading",
        "velocity_x", "velocity_y", "scenario_id", "start_timestamp", "end_timestamp", "num_timestamps",
        "focal_track_id", "city",
    )}  # fmt: skip
    tracks = [("AV", "vehicle", 1, 0.0, 6.0), ("7", "vehicle", 3, 15.0, 9.0), ("8", "pedestrian", 1, 40.0, 1.0),
              ("9", "static", 0, 30.0, 0.0)]  # fmt: skip
    for tid, otype, cat, x0, v in tracks:
        for step in range(0, 60):
            row = {"observed": step < 30, "track_id": tid, "object_type": otype, "object_category": cat,
                   "timestep": step, "position_x": x0 + v * step * 0.1, "position_y": 0.0, "heading": 0.0,
                   "velocity_x": v, "velocity_y": 0.0, "scenario_id": SID, "start_timestamp": 1e17,
                   "end_timestamp": 1e17 + 59e8, "num_timestamps": 60, "focal_track_id": "7", "city": "c"}  # fmt: skip
            for k, val in row.items():
                cols[k].append(val)
    return cols


def clean_map() -> dict[str, Any]:
    def pts(*xy: tuple[float, float]) -> list[dict[str, float]]:
        return [{"x": x, "y": y, "z": 0.0} for x, y in xy]

    lanes = {
        "1": {"id": 1, "centerline": pts((0, 0), (50, 0)), "successors": [2], "is_intersection": False,
              "lane_type": "VEHICLE", "left_lane_boundary": pts((0, 1.75), (50, 1.75)),
              "right_lane_boundary": pts((0, -1.75), (50, -1.75))},
        "2": {"id": 2, "successors": [], "is_intersection": True, "lane_type": "BUS",
              "left_lane_boundary": pts((50, 1.75), (100, 1.75)),
              "right_lane_boundary": pts((50, -1.75), (100, -1.75))},
    }  # fmt: skip
    crossings = {"5": {"id": 5, "edge1": pts((60, -3), (60, 3)), "edge2": pts((63, -3), (63, 3))}}
    return {"lane_segments": lanes, "pedestrian_crossings": crossings, "drivable_areas": {}}


def parquet_bytes(cols: dict[str, list[Any]]) -> bytes:
    buf = io.BytesIO()
    pq.write_table(pa.table(cols), buf)
    return buf.getvalue()


# --- mutations --------------------------------------------------------------------------------------------------


def mutate_parquet_bytes(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    b = bytearray(data)
    kind = rng.choice(["flip", "truncate", "zero", "insert"])
    if kind == "flip":
        for _ in range(rng.randint(1, 8)):
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
    elif kind == "truncate":
        del b[rng.randrange(len(b)) :]
    elif kind == "zero":
        start = rng.randrange(len(b))
        b[start : start + rng.randint(1, 64)] = bytes(min(64, len(b) - start))
    else:
        pos = rng.randrange(len(b))
        b[pos:pos] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 32)))
    return bytes(b), f"parquet bytes {kind}"


def mutate_columns(rng: random.Random, cols: dict[str, list[Any]]) -> tuple[dict[str, list[Any]], str]:
    col = rng.choice(sorted(cols))
    kind = rng.choice(["value", "value", "column", "drop", "rows"])
    if kind == "value":
        row = rng.randrange(len(cols[col]))
        value = rng.choice(HOSTILE)
        cols[col][row] = value
        # a column must keep one Arrow type: make it text when the value does not fit
        try:
            pa.array(cols[col])
        except (pa.ArrowInvalid, pa.ArrowTypeError, OverflowError):
            cols[col] = [None if v is None else str(v) for v in cols[col]]
        return cols, f"{col}[{row}] = {value!r}"
    if kind == "column":
        value = rng.choice(HOSTILE)
        cols[col] = [value] * len(cols[col])
        return cols, f"{col} = all {value!r}"
    if kind == "drop":
        del cols[col]
        return cols, f"drop {col}"
    n = len(cols["track_id"])
    keep = sorted(rng.sample(range(n), rng.randint(0, n)))
    return {k: [v[i] for i in keep] for k, v in cols.items()}, f"keep {len(keep)} rows"


def _slots(node: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = []
    items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else []
    for k, v in items:
        out.append((*path, k))
        out.extend(_slots(v, (*path, k)))
    return out


def mutate_map(rng: random.Random, doc: dict[str, Any]) -> tuple[str, str]:
    kind = rng.choice(["replace", "replace", "delete", "truncate", "deep"])
    if kind == "truncate":
        text = json.dumps(doc)
        cut = rng.randrange(len(text))
        return text[:cut], f"map text cut at {cut}"
    if kind == "deep":
        return '{"lane_segments": ' + "[" * 3000 + "]" * 3000 + "}", "map deep nesting"
    slot = rng.choice(_slots(doc))
    parent: Any = doc
    for k in slot[:-1]:
        parent = parent[k]
    if kind == "delete":
        del parent[slot[-1]]
        return json.dumps(doc), f"map delete {slot}"
    value = rng.choice(HOSTILE)
    parent[slot[-1]] = value
    return json.dumps(doc), f"map {slot} = {value!r}"


# --- one case ---------------------------------------------------------------------------------------------------


def run_case(root: Path, seed: int) -> tuple[str, str]:
    """Write the mutated scenario under ``root`` and build it: ("ok" | "error", what was done / the message)."""
    rng = random.Random(seed)
    folder = root / str(seed) / "val" / SID
    folder.mkdir(parents=True)
    cols, doc = clean_columns(), clean_map()
    map_text = json.dumps(doc)
    target = rng.choice(["parquet_bytes", "columns", "columns", "map", "map"])
    if target == "parquet_bytes":
        data, what = mutate_parquet_bytes(rng, parquet_bytes(cols))
    elif target == "columns":
        cols, what = mutate_columns(rng, cols)
        try:
            data = parquet_bytes(cols)
        except (pa.ArrowInvalid, pa.ArrowTypeError, OverflowError):
            data, what = parquet_bytes(clean_columns())[:100], what + " (unwritable: truncated file instead)"
    else:
        data = parquet_bytes(cols)
        map_text, what = mutate_map(rng, doc)
    (folder / f"scenario_{SID}.parquet").write_bytes(data)
    (folder / f"log_map_archive_{SID}.json").write_text(map_text)
    source = Av2Source(root / str(seed))
    _, table, _, error, _ = B.process_scene(source, PipelineConfig(), SID)
    if not error:
        assert table is not None
        return "ok", what
    assert "\n" not in error, (seed, what, error)
    assert error.startswith(("SourceFormatError: ", "MapError: ")), (seed, what, error)
    assert str(folder) in error, (seed, what, error)
    return "error", what


@pytest.mark.slow
def test_fuzz_av2(tmp_path: Path) -> None:
    outcomes: dict[str, int] = {"ok": 0, "error": 0}
    for seed in range(CASES):
        kind, _ = run_case(tmp_path, seed)
        outcomes[kind] += 1
    assert sum(outcomes.values()) == CASES
    assert outcomes["error"] > CASES // 3 and outcomes["ok"] > 10, outcomes  # both paths are exercised


def main(argv: list[str]) -> int:
    import tempfile
    from collections import Counter

    n = int(argv[0]) if argv else 2000
    seen: Counter[str] = Counter()
    with tempfile.TemporaryDirectory() as d:
        for seed in range(n):
            seen[run_case(Path(d), seed)[0]] += 1
    print(dict(seen))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
