"""The real AV2 scenario (../shared/realdata/av2) against its MCAP copy and per-track truth (issue 11 item 7).

Agreement: the histories and futures of every row built from the raw parquet equal the truth positions (at
the 10 Hz steps the rows' times fall on) within 1 cm, for both frame anchors. Against a build of the MCAP copy
on the same frames (``--anchor first``: the MCAP source takes every 5th snapshot from the first), the rows are
the same (actor, time) pairs with the same goal paths, labels and statistics. What differs, and why:
``scene_id`` / ``sample_id`` / ``map_name`` / ``split`` (scenario id vs MCAP file stem, city vs lane-map name),
the ego box (AV2 has no sizes: the AV gets the car class size here, the MCAP source its configured nuScenes ego
size 4.08 x 1.73 m), hence ``neighbors_size`` and the occupancy cells of the ego in a few ``goal_rasters``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from goalnet_data.geometry.transforms import world_from_actor
from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import PipelineConfig
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.sources.av2.build_source import Av2Config, Av2Source
from goalnet_data.sources.av2.map_archive import centerline_from_boundaries, load_map_archive

REPO = Path(__file__).resolve().parents[3]
REALDATA = Path(os.environ.get("GOALNET_REALDATA", REPO.parent / "shared" / "realdata"))
SCENARIO = "0a1e6f0a-1817-4a98-b02e-db8c9327d151"
AV2_ROOT = REALDATA / "av2"
MCAP = REALDATA / "mcap" / f"av2-{SCENARIO}.mcap"
TRUTH = REALDATA / "mcap" / f"av2-{SCENARIO}.truth.json"

pytestmark = [
    pytest.mark.realdata,
    pytest.mark.skipif(not (AV2_ROOT / SCENARIO).is_dir() or not TRUTH.is_file(), reason="realdata absent"),
]


def truth_tracks() -> dict[str, dict[int, tuple[float, float]]]:
    """actor id -> {timestamp_us: (x, y)} from the truth file (vehicles and the ego)."""
    data = json.loads(TRUTH.read_text())
    out: dict[str, dict[int, tuple[float, float]]] = {}
    for rec in [*data["vehicles"], data["ego"]]:
        out[str(rec["id"])] = {round(s[0] / 1000): (s[1], s[2]) for s in rec["samples"]}
    return out


def _world(table: dict[str, list[Any]], col: str, i: int) -> np.ndarray:
    pts = np.asarray(table[col][i], dtype=np.float64).reshape(-1, 2)
    return world_from_actor(pts, np.asarray(table["world_from_actor"][i]))


def _compare(table: dict[str, list[Any]], truth: dict[str, dict[int, tuple[float, float]]]) -> tuple[int, float]:
    """Check every valid history and future point against the truth; returns (points, max error m)."""
    n, worst = 0, 0.0
    for i, actor in enumerate(table["actor_id"]):
        t0 = table["timestamp_us"][i]
        track = truth[actor]
        for col, valid, times in (
            ("history_xy", "history_valid", [t0 - 500_000 * k for k in range(4, -1, -1)]),
            ("future_xy", "future_valid", [t0 + 500_000 * k for k in range(1, 13)]),
        ):
            xy = _world(table, col, i)
            ok = np.asarray(table[valid][i], dtype=bool)
            for k, t in enumerate(times):
                assert ok[k] == (t in track), (actor, col, t)
                if ok[k]:
                    err = float(np.hypot(*(xy[k] - np.array(track[t]))))
                    worst = max(worst, err)
                    n += 1
    return n, worst


@pytest.mark.parametrize("anchor", ["current", "first"])
def test_histories_and_futures_equal_the_truth_within_1cm(tmp_path: Path, anchor: str) -> None:
    build_dataset(Av2Source(AV2_ROOT, config=Av2Config(anchor=anchor)), tmp_path / "ds", PipelineConfig(), workers=1)
    table = open_dataset(str(tmp_path / "ds")).read_all().to_pydict()
    truth = truth_tracks()
    assert set(table["actor_id"]) <= set(truth)
    points, worst = _compare(table, truth)
    print(f"anchor={anchor}: {len(table['actor_id'])} rows, {points} points, max error {worst * 100:.3f} cm")
    assert points > 2000 and worst < 0.01


def test_rows_and_goal_statistics_agree_with_the_mcap_copy(tmp_path: Path) -> None:
    from goalnet_data.sources.mcap.build_source import McapSource

    raw = Av2Source(AV2_ROOT, config=Av2Config(anchor="first"))
    ra = build_dataset(raw, tmp_path / "a", PipelineConfig(), workers=1)
    rm = build_dataset(McapSource.from_inputs([MCAP]), tmp_path / "m", PipelineConfig(), workers=1)
    keys = ("goals_per_actor_mean", "goals_per_actor_std", "zero_goal_share", "followed_goal_share",
            "train_eligible_samples", "eval_eligible_samples")  # fmt: skip
    print("statistic                 av2 (raw)    mcap copy")
    for k in keys:
        print(f"{k:24s} {ra.statistics[k]!s:>11s} {rm.statistics[k]!s:>12s}")
        assert ra.statistics[k] == rm.statistics[k], k
    ta = open_dataset(str(tmp_path / "a")).read_all().to_pydict()
    tm = open_dataset(str(tmp_path / "m")).read_all().to_pydict()
    ka = {(a, t): i for i, (a, t) in enumerate(zip(ta["actor_id"], ta["timestamp_us"], strict=True))}
    km = {(a, t): i for i, (a, t) in enumerate(zip(tm["actor_id"], tm["timestamp_us"], strict=True))}
    assert set(ka) == set(km) and len(ka) > 300
    for col in ("num_goals", "goal_lane_ids", "goal_paths_xy", "goal_followed", "target_probs", "future_xy"):
        assert all(ta[col][ka[k]] == tm[col][km[k]] for k in ka), col
    assert set(ta["scene_id"]) == {SCENARIO} and set(tm["scene_id"]) == {MCAP.stem}


def test_computed_centerlines_follow_the_archived_ones() -> None:
    data, _ = load_map_archive(AV2_ROOT / SCENARIO / f"log_map_archive_{SCENARIO}.json")
    worst = 0.0
    for rec in data["lane_segments"].values():
        left = np.array([[p["x"], p["y"]] for p in rec["left_lane_boundary"]])
        right = np.array([[p["x"], p["y"]] for p in rec["right_lane_boundary"]])
        given = np.array([[p["x"], p["y"]] for p in rec["centerline"]])
        a, d = given[:-1], np.diff(given, axis=0)
        for pt in centerline_from_boundaries(left, right):
            t = np.clip(((pt - a) * d).sum(1) / np.maximum((d**2).sum(1), 1e-12), 0, 1)
            worst = max(worst, float(np.hypot(*(a + t[:, None] * d - pt).T).min()))
    assert worst < 0.25  # measured 0.17 m on the 71 lanes (the archive's centerlines are not 10-point midlines)


def test_real_scenario_report() -> None:
    sc = Av2Source(AV2_ROOT).load(SCENARIO)
    r = sc.report
    assert r is not None
    truth = json.loads(TRUTH.read_text())
    assert r["focal_track_id"] == str(truth["focal_track_id"])
    assert set(r["scored_track_ids"]) == {str(t) for t in truth["scored_track_ids"]}
    assert r["lanes"] == truth["expected"]["n_lanes"] and r["current_step"] == 49
    assert r["dangling_successors"] == 8  # PROVENANCE: 8 of 87 successor ids dangle outside the crop
