"""Build engines: Ray builds are byte-identical to local builds; engine choice and Ray errors."""

from __future__ import annotations

import dataclasses
import json
import os
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from goalnet_data.cli import main
from goalnet_data.errors import GoalnetError
from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import BuildOptions, PipelineConfig
from goalnet_data.pipeline.engine import EngineError, LocalEngine, RayEngine, make_engine
from goalnet_data.sources.mcap.build_source import McapConfig, McapSource
from goalnet_data.sources.mcap.writer import write_scene_mcap
from goalnet_data.testing import ToySource, toy_scene

SMALL = PipelineConfig(build=BuildOptions(shard_max_rows=300))
CODE_ROOT = str(Path(__file__).resolve().parents[2])


def manifest(path: Path) -> dict[str, Any]:
    m: dict[str, Any] = json.loads((path / "manifest.json").read_text())
    m.pop("created_at")
    return m


def shard_bytes(path: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted((path / "shards").glob("*.arrow"))}


def assert_same_dataset(a: Path, b: Path) -> None:
    ma, mb = manifest(a), manifest(b)
    assert len(ma["shards"]) >= 2, "the comparison needs several shards to check the order of results"
    assert ma == mb  # shard hashes, scenes per shard, statistics, skipped inputs, reports
    assert shard_bytes(a) == shard_bytes(b)


# --- without Ray ------------------------------------------------------------------------------------------


def test_make_engine_choices() -> None:
    assert make_engine("local", 3) == LocalEngine(3)
    assert make_engine("ray", 2) == RayEngine(address=None, num_cpus=2)
    assert make_engine("ray", 2, "ray://head:10001") == RayEngine(address="ray://head:10001", num_cpus=None)
    with pytest.raises(ValueError, match="engine must be one of"):
        make_engine("spark")
    with pytest.raises(ValueError, match="needs --engine ray"):
        make_engine("local", 1, "auto")
    with pytest.raises(ValueError, match="workers must be >= 1"):
        make_engine("ray", 0)


def test_missing_ray_is_one_clear_error(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(EngineError, match=r"pip install 'goalnet\[ray\]'"):
        build_dataset(ToySource(1), tmp_path / "ds", SMALL, engine=RayEngine())
    assert not (tmp_path / "ds" / "manifest.json").exists()


def test_nothing_to_build_starts_no_ray(tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")
    assert list(RayEngine().map_scenes(lambda *_: None, [], ToySource(1), SMALL)) == []
    assert not ray.is_initialized()


def test_cli_engine_flags_fail_in_one_line(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["build", "--source", "nuscenes", "--out", str(tmp_path / "ds"), "--no-progress"]
    assert main([*base, "--ray-address", "auto"]) == 1
    assert capsys.readouterr().err.strip() == "goalnet-data: error: --ray-address needs --engine ray"
    monkeypatch.setitem(sys.modules, "ray", None)
    assert main([*base, "--engine", "ray"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs Ray" in err[0]
    with pytest.raises(SystemExit):
        main([*base, "--engine", "dask"])


# --- with a real local Ray --------------------------------------------------------------------------------


@pytest.mark.slow
def test_cli_ray_build_is_byte_identical_and_stops_its_ray(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ray = pytest.importorskip("ray")
    assert not ray.is_initialized()
    pipe = tmp_path / "small.toml"
    pipe.write_text('name = "small"\n[build]\nshard_max_rows = 300\n')
    base = ["build", "--source", "nuscenes", "--pipeline", str(pipe), "--no-progress"]
    assert main([*base, "--out", str(tmp_path / "local"), "--workers", "1"]) == 0
    assert main([*base, "--out", str(tmp_path / "ray"), "--workers", "2", "--engine", "ray"]) == 0
    assert "built" in capsys.readouterr().out
    assert not ray.is_initialized()  # the private instance the build started is gone
    assert_same_dataset(tmp_path / "local", tmp_path / "ray")


@pytest.fixture(scope="module")
def ray_instance() -> Iterator[Any]:
    ray = pytest.importorskip("ray")
    if ray.is_initialized():
        ray.shutdown()
    env = {"env_vars": {"PYTHONPATH": CODE_ROOT}}  # the workers run this checkout's code
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, runtime_env=env)
    yield ray
    ray.shutdown()


@pytest.mark.slow
def test_ray_builds_match_local_on_a_running_instance(ray_instance: Any, tmp_path: Path) -> None:
    # scenes that fail are skipped and recorded in the same shard as locally; a window of 2 tasks in flight
    # makes later scenes finish before earlier ones are consumed
    toy = ToySource(6, broken=(2,))
    build_dataset(toy, tmp_path / "local", SMALL, workers=1)
    build_dataset(toy, tmp_path / "ray", SMALL, engine=RayEngine(max_in_flight=2))
    assert_same_dataset(tmp_path / "local", tmp_path / "ray")
    assert ray_instance.is_initialized()  # an instance the engine did not start is left running
    # per-window tasks of an MCAP log cut into windows
    scene = dataclasses.replace(toy_scene(3, 3, 10, 80, seed=2), scene_id="long")
    log = write_scene_mcap(tmp_path / "long.mcap", scene)
    src = McapSource.from_inputs([log], McapConfig(max_scene_s=12.0))
    assert len(src.scene_keys()) == 4
    pipe = PipelineConfig(build=BuildOptions(shard_max_rows=150))
    build_dataset(src, tmp_path / "mcap-local", pipe, workers=1)
    build_dataset(src, tmp_path / "mcap-ray", pipe, engine=RayEngine())
    assert_same_dataset(tmp_path / "mcap-local", tmp_path / "mcap-ray")
    # --strict stops at the broken scene, as locally, and publishes no dataset
    with pytest.raises(GoalnetError, match="scene toy-2: SourceFormatError"):
        build_dataset(toy, tmp_path / "strict", SMALL, strict=True, engine=RayEngine())
    assert not (tmp_path / "strict" / "manifest.json").exists()
    # a task that fails unexpectedly (os.path.join on a source object: TypeError) is one line naming the scene
    with pytest.raises(EngineError, match=r"^ray: scene toy-0: task failed: .*TypeError") as err:
        list(RayEngine().map_scenes(os.path.join, ["toy-0"], toy, SMALL))
    assert "\n" not in str(err.value)
