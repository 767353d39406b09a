"""The build: shards + manifest, determinism across worker counts, skip/resume/overwrite, round trips."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from goalnet_data.errors import GoalnetError
from goalnet_data.features import compute_frame_features
from goalnet_data.geometry.transforms import world_from_actor
from goalnet_data.pipeline.build import BuildRefusedError, build_dataset
from goalnet_data.pipeline.config import BuildOptions, PipelineConfig
from goalnet_data.pipeline.source import default_targets
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.shards.manifest import read_manifest
from goalnet_data.shards.tensors import ragged_to_numpy, to_numpy
from goalnet_data.shards.validate import validate_dataset
from goalnet_data.testing import ToySource

SMALL = PipelineConfig(build=BuildOptions(shard_max_rows=300))


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ds") / "toy"
    build_dataset(ToySource(4, broken=(2,)), out, SMALL, workers=1)
    return out


def shard_hashes(path: Path) -> list[str]:
    return [s["sha256"] for s in json.loads((path / "manifest.json").read_text())["shards"]]


def test_manifest_records_everything(built: Path) -> None:
    m = read_manifest(built).raw
    assert m["schema"]["name"] == "goalnet.actor_sample"
    assert m["pipeline"]["hash"] == SMALL.config_hash()
    assert m["source"]["kind"] == "toy"
    assert len(m["shards"]) >= 2
    scenes = [s for shard in m["shards"] for s in shard["scenes"]]
    assert scenes == ["toy-0", "toy-1", "toy-3"]  # in order, each in exactly one shard
    assert m["skipped"] == [{"input": "toy-2", "reason": m["skipped"][0]["reason"]}]
    assert "deliberately broken" in m["skipped"][0]["reason"]
    st = m["statistics"]
    assert st["samples"] == m["rows"] == sum(s["rows"] for s in m["shards"])
    assert 0.5 < st["goals_per_actor_mean"] < 4 and st["goals_per_actor_std"] > 0
    ds, problems = validate_dataset(str(built))
    assert problems == [] and ds is not None


def test_rows_round_trip_the_features(built: Path) -> None:
    table = open_dataset(str(built)).read_all()
    source = ToySource(4, broken=(2,))
    sc = source.load("toy-1")
    frame = 7
    agents = np.flatnonzero(default_targets(sc.scene)[frame])
    f = compute_frame_features(sc.scene, frame, agents)
    sel = np.flatnonzero(np.asarray(table.column("sample_id").to_pylist()) == f"toy-1-s{frame}")
    assert len(sel) == len(agents)
    sub = table.take(sel)
    pose = to_numpy(sub.column("world_from_actor"), (3,))
    np.testing.assert_allclose(pose[:, :2], f.states.xy)
    paths, offsets = ragged_to_numpy(sub.column("goal_paths_xy"), (80, 2))
    np.testing.assert_array_equal(offsets, f.goals.path_offsets)
    world = world_from_actor(paths.astype(np.float64), pose[f.goals.actor])
    np.testing.assert_allclose(world, f.goals.points, atol=2e-4)  # float32 storage
    rasters, _ = ragged_to_numpy(sub.column("goal_rasters"), (8, 80, 4))
    np.testing.assert_array_equal(rasters, f.rasters)
    probs, poff = ragged_to_numpy(sub.column("target_probs"), ())
    np.testing.assert_allclose(probs, f.labels.target_probs, rtol=1e-6)
    assert poff[-1] == f.goals.num_paths + len(agents)
    lanes = sub.column("goal_lane_ids").to_pylist()
    assert lanes[0] == [f.goals.lane_ids_of(p, sc.scene.lanes) for p in range(f.goals.path_offsets[1])]


def test_byte_identical_for_any_worker_count(built: Path, tmp_path: Path) -> None:
    out = tmp_path / "w2"
    build_dataset(ToySource(4, broken=(2,)), out, SMALL, workers=2)
    assert shard_hashes(out) == shard_hashes(built)
    for s in json.loads((out / "manifest.json").read_text())["shards"]:
        assert (out / s["path"]).read_bytes() == (built / s["path"]).read_bytes()


def test_unchanged_rebuild_is_skipped_and_changed_config_refused(tmp_path: Path) -> None:
    src = ToySource(2)
    first = build_dataset(src, tmp_path / "d", SMALL)
    again = build_dataset(src, tmp_path / "d", SMALL)
    assert again.up_to_date and not first.up_to_date and again.rows == first.rows
    before = shard_hashes(tmp_path / "d")
    other = PipelineConfig(build=BuildOptions(shard_max_rows=10_000))
    with pytest.raises(BuildRefusedError, match="--overwrite"):
        build_dataset(src, tmp_path / "d", other)
    assert shard_hashes(tmp_path / "d") == before  # untouched
    redone = build_dataset(src, tmp_path / "d", other, overwrite=True)
    assert not redone.up_to_date and redone.shards == 1 < first.shards
    assert read_manifest(tmp_path / "d").raw["pipeline"]["hash"] == other.config_hash()
    assert validate_dataset(str(tmp_path / "d"))[1] == []


def test_crashed_build_resumes_and_gives_the_same_shards(built: Path, tmp_path: Path) -> None:
    out = tmp_path / "resume"
    src = ToySource(4, broken=(2,))
    build_dataset(src, out, SMALL)
    manifest = json.loads((out / "manifest.json").read_text())
    # simulate a crash before the last shard and the manifest were written
    (out / "manifest.json").unlink()
    last = manifest["shards"][-1]["path"]
    (out / last).unlink()
    (out / last.replace("shards/", "_build/").replace(".arrow", ".json")).unlink()
    # the killed build's temporary file of that shard (its name was journaled before the file was created)
    (out / "shards" / f".{Path(last).name}.123.tmp").write_bytes(b"half-written")
    res = build_dataset(src, out, SMALL)
    assert res.resumed_shards == len(manifest["shards"]) - 1
    assert shard_hashes(out) == shard_hashes(built)
    assert not list((out / "shards").glob("*.tmp"))
    assert validate_dataset(str(out))[1] == []


def test_strict_makes_a_broken_scene_fatal(tmp_path: Path) -> None:
    with pytest.raises(GoalnetError, match=r"toy-1.*deliberately broken"):
        build_dataset(ToySource(2, broken=(1,)), tmp_path / "s", SMALL, strict=True)
    assert not (tmp_path / "s" / "manifest.json").exists()


@pytest.mark.parametrize("damage", ["flip", "missing", "truncate"])
def test_validate_catches_damage(built: Path, tmp_path: Path, damage: str) -> None:
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(built, copy)
    shard = copy / json.loads((copy / "manifest.json").read_text())["shards"][0]["path"]
    data = bytearray(shard.read_bytes())
    if damage == "flip":
        data[len(data) // 2] ^= 0x01
        shard.write_bytes(bytes(data))
    elif damage == "missing":
        shard.unlink()
    else:
        shard.write_bytes(bytes(data[: len(data) // 3]))
    _, problems = validate_dataset(str(copy))
    assert problems, damage
    assert shard.name in problems[0]
