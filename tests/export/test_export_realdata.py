"""Report and Foxglove export of the real nuScenes-mini copy (../shared/realdata/nuscenes-mini; skipped when absent)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from hand_rows import read_back

from goalnet_data.export.mcap import TOPICS, export_dataset_mcap
from goalnet_data.report import write_report
from goalnet_data.shards.dataset import open_dataset

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "sources" / "nuscenes"))
from nuscenes_paths import REALDATA_MINI, has_realdata

pytestmark = [
    pytest.mark.realdata,
    pytest.mark.skipif(not has_realdata(), reason=f"nuScenes-mini not found at {REALDATA_MINI}"),
]


@pytest.fixture(scope="module")
def mini_val(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from goalnet_data.pipeline.build import build_dataset
    from goalnet_data.pipeline.config import load_pipeline
    from goalnet_data.sources.nuscenes.build_source import NuScenesSource

    out = tmp_path_factory.mktemp("real") / "mini_val"
    build_dataset(NuScenesSource(REALDATA_MINI, "v1.0-mini", "mini_val"), out, load_pipeline(None), workers=1)
    return out


def test_report_explains_the_zero_goal_share(mini_val: Path, tmp_path: Path) -> None:
    report = write_report(open_dataset(str(mini_val)), tmp_path / "r.html", title="mini_val", samples=2)
    codes = {f.code for f in report.warnings}
    assert "zero_goals_standing" in codes
    body = (tmp_path / "r.html").read_text(encoding="utf-8")
    assert "no parked attribute" in body and report.images >= 5


def test_export_one_real_scene(mini_val: Path, tmp_path: Path) -> None:
    ds = open_dataset(str(mini_val))
    table = ds.read_all()
    scene = table.column("scene_id")[0].as_py()
    summary = export_dataset_mcap(ds, tmp_path / "s.mcap", scenes=[scene])
    got = read_back(tmp_path / "s.mcap")
    mine = [s for s in table.column("scene_id").to_pylist() if s == scene]
    assert sum(len(m.entities) for _, _, m in got[TOPICS["objects"]]) == len(mine)
    assert len(got[TOPICS["objects"]]) == summary.samples == len(
        {s for s, sc in zip(table.column("sample_id").to_pylist(), table.column("scene_id").to_pylist(), strict=True)
         if sc == scene}
    )  # fmt: skip


def test_real_scene_builds_again_through_source_mcap(mini_val: Path, tmp_path: Path) -> None:
    """The export's lane map (from the rows' map context) gives the same rows again.

    The map context stores lanes resampled every 2 m, simplified to 5 cm and rounded to 1/64 m (schema 1.1.0):
    chords on curves shorten the lanes, and the lane map the export merges from the clipped pieces of every row's
    window is not the source map: goal paths near a lane end or a junction can differ. Keys, poses and futures
    agree exactly; the goal count in at least 90 % of the rows (measured here: see the assertion message).
    """
    import numpy as np

    from goalnet_data.pipeline.build import build_dataset
    from goalnet_data.pipeline.config import load_pipeline
    from goalnet_data.sources.mcap.build_source import McapConfig, McapSource

    ds = open_dataset(str(mini_val))
    table = ds.read_all()
    scene = table.column("scene_id")[0].as_py()
    export_dataset_mcap(ds, tmp_path / "s.mcap", scenes=[scene])
    source = McapSource.from_inputs([tmp_path / "s.mcap"], McapConfig(map_root=str(REALDATA_MINI / "maps")))
    build_dataset(source, tmp_path / "again", load_pipeline(None), workers=1)
    want = {(r["timestamp_us"], r["actor_id"]): r for r in table.to_pylist() if r["scene_id"] == scene}
    got = {(r["timestamp_us"], r["actor_id"]): r for r in open_dataset(str(tmp_path / "again")).read_all().to_pylist()}
    assert got.keys() == want.keys()
    same_goals = 0
    for key, r in got.items():
        w = want[key]
        np.testing.assert_allclose(r["world_from_actor"], w["world_from_actor"], atol=1e-6)
        same_goals += int(r["num_goals"] == w["num_goals"])
        if w["has_full_future"]:
            np.testing.assert_allclose(r["future_xy"], w["future_xy"], atol=1e-4)
    assert same_goals >= 0.9 * len(got), (same_goals, len(got))
