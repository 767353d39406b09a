"""Real recorded logs (../shared/realdata/mcap, non-commercial terms: never copied into the repo) build, and give
what their .truth.json says they hold."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from goalnet_data.errors import SourceFormatError
from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import PipelineConfig
from goalnet_data.shards.manifest import read_manifest
from goalnet_data.sources.mcap.build_source import McapSource
from goalnet_data.sources.mcap.reader import read_log
from goalnet_data.sources.mcap.tracks import TrackConfig, build_tracks

pytestmark = pytest.mark.realdata

SHARED = Path(__file__).resolve().parents[4] / "shared" / "realdata"
MCAP_DIR = SHARED / "mcap"
NUSCENES_STYLE = "av2-0a1e6f0a-1817-4a98-b02e-db8c9327d151-nuscenes2mcap-style"
LOGS = sorted(p.stem for p in MCAP_DIR.glob("*.mcap")) if MCAP_DIR.is_dir() else []
WITH_MAP = [n for n in LOGS if n != NUSCENES_STYLE]


def truth(name: str) -> dict[str, Any]:
    out: dict[str, Any] = json.loads((MCAP_DIR / f"{name}.truth.json").read_text())
    return out


def need(path: Path) -> None:
    if not path.exists():
        pytest.skip(f"{path} not present")


def _samples_at(samples: list[list[float]], t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = np.asarray(samples)
    j = np.searchsorted(s[:, 0], t_ns)
    j = np.clip(j, 0, len(s) - 1)
    hit = np.abs(s[j, 0] - t_ns) < 1e6
    return s[j], hit


@pytest.mark.parametrize("name", WITH_MAP or ["<none>"])
def test_real_log_matches_its_truth(name: str) -> None:
    need(MCAP_DIR / f"{name}.mcap")
    tr_json = truth(name)
    exp = tr_json["expected"]
    loaded = McapSource.from_inputs([MCAP_DIR / f"{name}.mcap"]).load(name)
    rep = loaded.report
    assert rep is not None
    assert rep["tracks"]["snapshots"] == exp["n_snapshots"]
    assert rep["messages"]["entities"] == sum(exp["snapshot_entity_counts"])
    assert rep["tracks"]["id_collisions"]["snapshots_with_collisions"] == 0
    tracks = loaded.scene.tracks
    non_ego = [i for i, e in zip(tracks.ids, tracks.is_ego, strict=True) if not e]
    assert rep["tracks"]["id_collisions"]["tracks"] == exp["n_object_tracks"]
    assert len(non_ego) + rep["tracks"]["tracks_without_frames"] == exp["n_object_tracks"]
    assert bool(tracks.is_ego.any()) == (exp["ego_id"] is not None)
    m = rep["map"]
    assert m["lanes"] + len(m["repairs"]["dropped_lanes"]) == exp["n_lanes"]
    assert m["repairs"]["unknown_successors"] == exp["n_successor_refs_unresolved"]
    assert m["stop_lines"] == exp["n_stop_lines"] and m["traffic_lights"] == exp["n_traffic_lights"]
    assert rep["messages"].get("light_state_messages", 0) == exp["n_tl_state_msgs"]
    # every frame is a 2 Hz pick of the snapshots; positions and headings are the recorded ones
    assert np.all(np.diff(tracks.timestamps_us) >= 450_000)
    t_ns = tracks.timestamps_us * 1000
    ids = list(tracks.ids)
    checked = 0
    for v in tr_json["vehicles"] + ([tr_json["ego"]] if tr_json.get("ego") else []):
        a = ids.index("ego") if v is tr_json.get("ego") else ids.index(v["id"]) if v["id"] in ids else -1
        if a < 0:
            continue
        s, hit = _samples_at(v["samples"], t_ns)
        ok = hit & tracks.valid[a]
        assert ok.sum() > 0 or not hit.any()
        np.testing.assert_allclose(tracks.x[a, ok], s[ok, 1], atol=2e-3)
        np.testing.assert_allclose(tracks.y[a, ok], s[ok, 2], atol=2e-3)
        dyaw = (tracks.yaw[a, ok] - s[ok, 3] + np.pi) % (2 * np.pi) - np.pi
        assert np.abs(dyaw).max(initial=0.0) < 2e-3
        checked += int(ok.sum())
    assert checked > 0


def test_real_logs_build_into_one_dataset(tmp_path: Path) -> None:
    need(MCAP_DIR)
    src = McapSource.from_inputs([MCAP_DIR])
    result = build_dataset(src, tmp_path / "real", PipelineConfig(), workers=2)
    m = read_manifest(tmp_path / "real").raw
    assert sorted(m["ingest_reports"]) == WITH_MAP
    assert [s["input"] for s in m["skipped"]] == [NUSCENES_STYLE]
    assert "no usable lane map" in m["skipped"][0]["reason"] and "'austin'" in m["skipped"][0]["reason"]
    assert result.rows == sum(r["target_rows"] for r in m["ingest_reports"].values()) > 1000


def test_nuscenes2mcap_style_log_collisions_never_merge_coexisting_objects() -> None:
    path = MCAP_DIR / f"{NUSCENES_STYLE}.mcap"
    need(path)
    with pytest.raises(SourceFormatError, match="location 'austin' needs --map-root") as err:
        McapSource.from_inputs([path])
    assert "\n" not in str(err.value) and "/semantic_map" in str(err.value)
    tj = truth(NUSCENES_STYLE)
    c = read_log(path)
    res, _ = build_tracks(c.snapshots, c.transforms, TrackConfig())
    col = res.report["id_collisions"]
    assert col["snapshots_with_collisions"] == tj["expected"]["n_snapshots_with_collisions"] == 22
    assert col["colliding_ids"] == sum(1 for v in tj["id_map"].values() if len(v) > 1)
    assert len(c.snapshots.ids) == tj["expected"]["n_unique_entity_ids"]
    tr = res.tracks
    t_ns = tr.timestamps_us * 1000
    spans = {}
    for v in tj["vehicles"]:
        s = np.asarray(v["samples"])
        spans[v["id"]] = (s[0, 0], s[-1, 0])
    for a in np.flatnonzero(~tr.is_ego):
        owners: set[str] = set()
        for f in np.flatnonzero(tr.valid[a]):
            for v in tj["vehicles"]:
                s, hit = _samples_at(v["samples"], t_ns[f : f + 1])
                if hit[0] and np.hypot(s[0, 1] - tr.x[a, f], s[0, 2] - tr.y[a, f]) < 0.01:
                    owners.add(v["id"])
        # a track may only join truth tracks that never coexist (the same physical object re-identified)
        for o1 in owners:
            for o2 in owners - {o1}:
                (a1, b1), (a2, b2) = spans[o1], spans[o2]
                assert b1 < a2 or b2 < a1, (tr.ids[a], o1, o2)


def test_log_without_tracked_objects_says_what_it_found() -> None:
    path = SHARED / "mcap-other" / "ouster-lidar-ros1.mcap"
    need(path)
    with pytest.raises(SourceFormatError) as err:
        McapSource.from_inputs([path])
    msg = str(err.value)
    assert "\n" not in msg and "no tracked-object channel" in msg
    assert "/os1_cloud_node/points (sensor_msgs/PointCloud2, ros1msg/ros1" in msg
