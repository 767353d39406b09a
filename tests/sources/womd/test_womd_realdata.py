"""The two real WOMD scenarios (../shared/realdata/womd) against their MCAP copies and truth (issue 11 item 7).

Agreement: every history and future point built from the raw TFRecords equals the truth position (at the step
the row's time falls on) within 1 cm. Against builds of the MCAP copies the rows are the same (actor, time)
pairs (MCAP times carry an assumed epoch of 1.6e18 ns, subtracted here) and the goal statistics agree within
1 %. What differs, and why: the MCAP lane maps store centerlines rounded to the millimetre (0.5 mm at most), so
a few borderline root-lane and branch decisions of the 2 m / 80 m goal-path rule differ (8-goal vs 9-goal
rows); the MCAP ego is called ``ego`` (here: its WOMD track id) and has the MCAP source's configured size (here:
its real WOMD box), which changes ``neighbors_size`` and some raster cells.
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
from goalnet_data.sources.womd.build_source import WomdConfig, WomdSource

REPO = Path(__file__).resolve().parents[3]
REALDATA = Path(os.environ.get("GOALNET_REALDATA", REPO.parent / "shared" / "realdata"))
CASES = {"637f20cafde22ff8": "motion_data_one_scenario", "ee519cf571686d19": "womd_scenario_input"}
EPOCH_US = 1_600_000_000_000_000

pytestmark = [
    pytest.mark.realdata,
    pytest.mark.skipif(not (REALDATA / "womd" / "womd_scenario_input.tfrecord").is_file(), reason="realdata absent"),
]


def _truth(sid: str) -> dict[str, dict[int, tuple[float, float]]]:
    data = json.loads((REALDATA / "mcap" / f"waymo-{sid}.truth.json").read_text())
    return {
        str(r["id"]): {round(s[0] / 1000) - EPOCH_US: (s[1], s[2]) for s in r["samples"]}
        for r in [*data["vehicles"], data["ego"]]
    }


def _rows(table: dict[str, list[Any]]) -> dict[tuple[str, int], int]:
    return {(a, t): i for i, (a, t) in enumerate(zip(table["actor_id"], table["timestamp_us"], strict=True))}


@pytest.mark.parametrize("sid", list(CASES))
def test_histories_and_futures_equal_the_truth_within_1cm(tmp_path: Path, sid: str) -> None:
    src = WomdSource([REALDATA / "womd" / f"{CASES[sid]}.tfrecord"])
    build_dataset(src, tmp_path / "ds", PipelineConfig(), workers=1)
    t = open_dataset(str(tmp_path / "ds")).read_all().to_pydict()
    truth = _truth(sid)
    steps = sorted({t for track in truth.values() for t in track})  # the scenario's step times, us
    assert len(steps) == 91
    n, worst, interpolated = 0, 0.0, 0
    for i, actor in enumerate(t["actor_id"]):
        pose = np.asarray(t["world_from_actor"][i])
        k0 = steps.index(t["timestamp_us"][i])
        for col, ok_col, ks in (("history_xy", "history_valid", range(k0 - 20, k0 + 1, 5)),
                                ("future_xy", "future_valid", range(k0 + 5, k0 + 61, 5))):  # fmt: skip
            xy = world_from_actor(np.asarray(t[col][i], dtype=np.float64).reshape(-1, 2), pose)
            ok = np.asarray(t[ok_col][i], dtype=bool)
            for j, k in enumerate(ks):
                track = truth[actor]
                want = track.get(steps[k]) if 0 <= k < len(steps) else None
                if want is None and ok[j]:
                    # missing at this step: the pipeline interpolates between the frames around it (<= 1 s apart)
                    lo, hi = track.get(steps[k - 5]), track.get(steps[k + 5]) if k + 5 < len(steps) else None
                    assert lo is not None and hi is not None, (actor, col, k)
                    f = (steps[k] - steps[k - 5]) / (steps[k + 5] - steps[k - 5])
                    want = (lo[0] + f * (hi[0] - lo[0]), lo[1] + f * (hi[1] - lo[1]))
                    interpolated += 1
                assert ok[j] == (want is not None), (actor, col, k)
                if want is not None:
                    worst = max(worst, float(np.hypot(*(xy[j] - np.array(want)))))
                    n += 1
    print(f"{sid}: {len(t['actor_id'])} rows, {n} points ({interpolated} interpolated), max {worst * 100:.3f} cm")
    assert n > 5000 and worst < 0.01


@pytest.mark.slow
@pytest.mark.parametrize("sid", list(CASES))
def test_goal_statistics_side_by_side_with_the_mcap_copy(tmp_path: Path, sid: str) -> None:
    from goalnet_data.sources.mcap.build_source import McapSource

    ra = build_dataset(WomdSource([REALDATA / "womd" / f"{CASES[sid]}.tfrecord"]), tmp_path / "a", PipelineConfig())
    rm = build_dataset(McapSource.from_inputs([REALDATA / "mcap" / f"waymo-{sid}.mcap"]), tmp_path / "m",
                       PipelineConfig())  # fmt: skip
    print(f"{sid}: statistic               womd (raw)   mcap copy")
    for k in ("goals_per_actor_mean", "goals_per_actor_std", "zero_goal_share", "followed_goal_share",
              "train_eligible_samples", "eval_eligible_samples"):  # fmt: skip
        print(f"  {k:24s} {ra.statistics[k]!s:>11s} {rm.statistics[k]!s:>11s}")
    for k in ("zero_goal_share", "followed_goal_share", "train_eligible_samples", "eval_eligible_samples"):
        assert ra.statistics[k] == rm.statistics[k], k
    assert ra.statistics["goals_per_actor_mean"] == pytest.approx(rm.statistics["goals_per_actor_mean"], rel=0.01)
    ta = open_dataset(str(tmp_path / "a")).read_all().to_pydict()
    tm = open_dataset(str(tmp_path / "m")).read_all().to_pydict()
    tm["timestamp_us"] = [t - EPOCH_US for t in tm["timestamp_us"]]
    ka, km = _rows(ta), _rows(tm)
    assert set(ka) == set(km)
    same_goals = np.mean([ta["num_goals"][ka[k]] == tm["num_goals"][km[k]] for k in ka])
    print(f"  rows {len(ka)}, same number of goal paths in {100 * same_goals:.2f} %")
    assert same_goals > 0.99
    assert all(ta["future_xy"][ka[k]] == tm["future_xy"][km[k]] for k in ka)


def test_tracks_to_predict_sdc_and_signals_of_the_real_records() -> None:
    src = WomdSource([REALDATA / "womd" / "motion_data_one_scenario.tfrecord"], WomdConfig(targets="predict"))
    sc = src.load(src.scene_keys()[0])
    truth = json.loads((REALDATA / "mcap" / "waymo-637f20cafde22ff8.truth.json").read_text())
    assert sc.report is not None
    assert set(sc.report["tracks_to_predict"]) == set(truth["tracks_to_predict"])
    assert sc.report["sdc_track_id"] == str(truth["ego"]["id"])
    assert sc.report["lane_repairs"]["dropped_lanes"] == ["529"]  # the one-point lane (PROVENANCE quirk)
    rows_of = {str(sc.scene.tracks.ids[a]) for a in np.flatnonzero(sc.targets.any(axis=0))}
    assert rows_of == set(truth["tracks_to_predict"])
    assert len(sc.scene.traffic_lights) == truth["expected"]["n_traffic_lights"]
    assert len([s for s in sc.scene.stop_lines if s.id.startswith("stop_sign")]) == truth["expected"]["n_stop_lines"]
