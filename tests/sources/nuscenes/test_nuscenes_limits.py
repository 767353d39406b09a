"""Hostile nuScenes inputs are bounded and non-physical agents never reach a shard.

Each case edits the hand-made dataroot (two scenes on one map): a limit violation is a one-line typed error for the
scenes it concerns (skipped and recorded), a non-physical agent is dropped and counted by reason, and the rest
builds as it did before.
"""

from __future__ import annotations

import json
import tracemalloc
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from nuscenes_handmade import HandMade, make_dataroot, tok

from goalnet_data.errors import InputLimitError, SourceFormatError
from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import PipelineConfig
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.shards.manifest import read_manifest
from goalnet_data.sources.nuscenes import load_map
from goalnet_data.sources.nuscenes.build_source import NuScenesSource


def first_lane_path(data: dict[str, Any]) -> dict[str, Any]:
    lane = data["lane"][0]["token"]
    path: dict[str, Any] = data["arcline_path_3"][lane][0]
    return path


def edit_map(hm: HandMade, fn: Callable[[dict[str, Any]], None]) -> None:
    data = hm.read_map()
    fn(data)
    hm.write_map(data)


def build(hm: HandMade, out: Path) -> Any:
    # allow_empty: some cases skip every scene, and the skip records are what these tests read
    return build_dataset(NuScenesSource(hm.root, hm.version), out, PipelineConfig(), allow_empty=True)


@pytest.mark.parametrize("segments", [[0.0, 1e7, 0.0], [1e9, 0.0, 0.0], [1e308, 1e308, 1e308]])
def test_a_huge_arcline_is_refused_before_it_is_discretized(tmp_path: Path, segments: list[float]) -> None:
    hm = make_dataroot(tmp_path / "root")
    edit_map(hm, lambda d: first_lane_path(d).update(segment_length=segments))
    tracemalloc.start()
    try:
        with pytest.raises(InputLimitError, match="lane length") as info:
            load_map(hm.root, "singapore-onenorth")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 64 * 2**20  # [0, 1e7, 0] reached 9 GB RSS before the check
    lane = hm.read_map()["lane"][0]["token"]
    assert "\n" not in str(info.value) and f"record {lane}: field arcline_path_3" in str(info.value)
    result = build(hm, tmp_path / "out")  # every scene of the map is skipped and recorded, none is built
    assert result.rows == 0 and len(result.skipped) == 2
    assert all("InputLimitError" in s["reason"] and "lane length" in s["reason"] for s in result.skipped)


def test_every_lane_zero_length_is_a_map_error_not_a_hang(tmp_path: Path) -> None:
    hm = make_dataroot(tmp_path / "root")

    def flatten(d: dict[str, Any]) -> None:
        for paths in d["arcline_path_3"].values():
            for p in paths:
                p["segment_length"] = [0.0, 0.0, 0.0]

    edit_map(hm, flatten)
    result = build(hm, tmp_path / "out")
    assert result.rows == 0 and len(result.skipped) == 2
    assert all("MapError" in s["reason"] and "two or more distinct" in s["reason"] for s in result.skipped)


def test_deeply_nested_json_is_a_typed_error(tmp_path: Path) -> None:
    hm = make_dataroot(tmp_path / "root")
    text = hm.table_path("sample").read_text()
    hm.table_path("sample").write_text(text.rstrip()[:-1] + ", " + "[" * 5000 + "]" * 5000 + "]")
    with pytest.raises(InputLimitError, match="nesting"):
        NuScenesSource(hm.root, hm.version)
    edit_map(hm, lambda d: d.update(extra=json.loads("[" * 100 + "]" * 100)))
    with pytest.raises(InputLimitError, match="101 levels deep"):
        load_map(hm.root, "singapore-onenorth")


@pytest.mark.parametrize("value", [2**70, -1, 2**63])
def test_a_sample_timestamp_out_of_range_is_a_typed_error(tmp_path: Path, value: int) -> None:
    hm = make_dataroot(tmp_path / "root")
    rows = hm.read("sample")
    rows[1]["timestamp"] = value
    hm.write("sample", rows)
    with pytest.raises(InputLimitError, match="timestamp") as info:
        NuScenesSource(hm.root, hm.version)
    assert rows[1]["token"] in str(info.value) and "sample.json" in str(info.value)


def test_an_error_message_carries_a_bounded_value(tmp_path: Path) -> None:
    hm = make_dataroot(tmp_path / "root")
    rows = hm.read("sample")
    rows[0]["timestamp"] = [list(range(100_000))]
    hm.write("sample", rows)
    with pytest.raises(SourceFormatError) as info:
        NuScenesSource(hm.root, hm.version)
    assert len(str(info.value)) < 400 and "\n" not in str(info.value)


def _annotation(hm: HandMade, instance: str, frame: int) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    rows = hm.read("sample_annotation")
    want = tok(f"{instance}-a{frame}")
    return rows, next(r for r in rows if r["token"] == want)


@pytest.mark.parametrize(
    ("field", "value", "reason"),
    [
        ("size", [1.9, 1e308, 1.6], "size_out_of_range"),
        ("size", [1.9, 0.0, 1.6], "size_out_of_range"),
        ("size", [-4.0, 4.5, 1.6], "size_out_of_range"),
        ("size", [1.9, 31.0, 1.6], "size_out_of_range"),
        ("translation", [1e15, 1.0, 0.9], "position_out_of_range"),
        ("translation", [60.0, 1.0, 0.9], "speed_out_of_range"),  # 52 m in 0.5 s
        ("rotation", [0.0, 0.0, 0.0, 0.0], "bad_quaternion"),
        ("rotation", [2.0, 0.0, 0.0, 0.0], "bad_quaternion"),
    ],
)
def test_a_non_physical_agent_is_dropped_and_counted(
    tmp_path: Path, field: str, value: list[float], reason: str
) -> None:
    clean = make_dataroot(tmp_path / "clean")
    ref = build(clean, tmp_path / "ref")
    hm = make_dataroot(tmp_path / "root")
    rows, ann = _annotation(hm, "car-A", 3)
    ann[field] = value
    hm.write("sample_annotation", rows)
    result = build(hm, tmp_path / "out")
    table = open_dataset(str(tmp_path / "out")).read_all()
    ref_table = open_dataset(str(tmp_path / "ref")).read_all()
    assert tok("car-A") in ref_table.column("actor_id").to_pylist()
    assert tok("car-A") not in table.column("actor_id").to_pylist()
    # car-B's scene is untouched: its rows are the clean build's
    b = [r for r in ref_table.to_pylist() if r["actor_id"] == tok("car-B")]
    assert b and [r for r in table.to_pylist() if r["actor_id"] == tok("car-B")] == b
    assert result.rows == ref.rows - sum(r["actor_id"] == tok("car-A") for r in ref_table.to_pylist())
    for name in ("length_m", "width_m", "speed_mps"):
        assert np.isfinite(np.asarray(table.column(name).to_numpy())).all()
    manifest = read_manifest(tmp_path / "out").raw
    report = manifest["ingest_reports"][tok("scene-0061")]
    assert report["agents_dropped"][reason] == 1 and sum(report["agents_dropped"].values()) == 1
    assert manifest["statistics"]["agents_dropped"][reason] == 1


def test_a_map_wider_than_the_extent_limit_is_refused(tmp_path: Path) -> None:
    hm = make_dataroot(tmp_path / "root")
    edit_map(hm, lambda d: first_lane_path(d).update(start_pose=[5e6, 0.0, 0.0]))  # 5,000 km from the others
    with pytest.raises(InputLimitError, match="map extent"):
        load_map(hm.root, "singapore-onenorth")
    edit_map(hm, lambda d: first_lane_path(d).update(start_pose=[2e8, 0.0, 0.0]))
    with pytest.raises(InputLimitError, match=r"\|x\|, \|y\|"):
        load_map(hm.root, "singapore-onenorth")


def test_a_scene_too_large_for_dense_tracks_is_refused_before_allocating(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from goalnet_data.limits import InputLimits
    from goalnet_data.sources.nuscenes import reader

    hm = make_dataroot(tmp_path / "root")
    monkeypatch.setattr(reader, "DEFAULT_LIMITS", InputLimits(max_track_cells=10))  # scene-0061: 3 agents x 6
    result = build(hm, tmp_path / "out")
    assert [s["reason"].split(":")[0] for s in result.skipped] == ["InputLimitError"]
    assert "scene-0061" in result.skipped[0]["reason"] and "track cells 18" in result.skipped[0]["reason"]
    assert result.rows > 0  # scene-0103 (2 x 3) still builds
