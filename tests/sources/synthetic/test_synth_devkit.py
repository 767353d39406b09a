"""Conformance with the official reader: nuscenes-devkit (in its own venv) loads generated datasets.

The devkit pins numpy<2, so it lives in ``.venv-devkit/`` (created by ``scripts/ci-devkit-venv.sh``, which
``.ci/run`` calls) or wherever ``GOALNET_DEVKIT_PYTHON`` points. This test writes a dataset, writes what the
generator intended (lane discretizations, connectivity, PredictHelper past/future, split entries) and runs
``devkit_conformance.py`` with the devkit's python to compare.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from goalnet_data.scene import AgentCategory
from goalnet_data.sources.synthetic import CityStyle, World, WorldConfig, generate_world
from goalnet_data.sources.synthetic.nuscenes_writer import PREDICTION_CATEGORIES, write_nuscenes

REPO = Path(__file__).resolve().parents[3]
SCRIPT = Path(__file__).with_name("devkit_conformance.py")


def devkit_python() -> Path | None:
    env = os.environ.get("GOALNET_DEVKIT_PYTHON")
    cand = Path(env) if env else REPO / ".venv-devkit" / "bin" / "python"
    return cand if cand.exists() else None


def helper_window(ts: np.ndarray, valid: np.ndarray, xy: np.ndarray, k: int, seconds: float, step: int) -> list:
    """PredictHelper._iterate on the generator's tracks (one agent): the annotated keyframes it returns."""
    frames = np.flatnonzero(valid)
    pos = int(np.searchsorted(frames, k))
    seq = frames[pos + 1 :] if step > 0 else frames[:pos][::-1]
    out: list[list[float]] = []
    for f in seq:
        if len(out) >= int(2 * seconds):
            break
        if abs(int(ts[f]) - int(ts[k])) / 1e6 >= seconds + 0.15:
            break
        out.append([float(xy[f, 0]), float(xy[f, 1])])
    return out


def devkit_agent_frame(points: np.ndarray, origin: np.ndarray, yaw: float) -> list:
    """The devkit's agent frame: +y along the heading, +x to the right (PredictHelper in_agent_frame=True)."""
    theta = np.pi / 2 - yaw
    c, s = np.cos(theta), np.sin(theta)
    d = points - origin
    return np.stack([c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1]], axis=-1).tolist()


def backward_speed(ts: np.ndarray, valid: np.ndarray, xy: np.ndarray, k: int) -> float | None:
    """PredictHelper.get_velocity_for_agent: speed to the previous annotation (None: NaN in the devkit)."""
    prev = np.flatnonzero(valid[:k])
    if not len(prev):
        return None
    p = int(prev[-1])
    dt = 1e-6 * int(ts[k]) - 1e-6 * int(ts[p])  # as the devkit: absolute seconds, then the difference
    if dt > 1.5:
        return None
    return float(np.linalg.norm(xy[k] - xy[p]) / dt)


def expected_of(world: World, prediction: dict[str, list[str]], rng: np.random.Generator) -> dict[str, Any]:
    net = world.network
    incoming: dict[str, list[str]] = {lane.id: [] for lane in net.lanes}
    for lane in net.lanes:
        for s in lane.successors:
            incoming[s].append(lane.id)
    lanes = {
        lane.id: {"poses": lane.poses(1.0).tolist(), "outgoing": list(lane.successors), "incoming": incoming[lane.id]}
        for lane in net.lanes
    }
    queries = []
    for sc in world.scenes:
        tr = sc.scene.tracks
        samples = [hex_sample(world, sc.index, k) for k in range(tr.num_frames)]
        agents = [a for a in range(tr.num_agents) if not tr.is_ego[a] and tr.valid[a].any()]
        picks = [(a, int(k)) for a in agents for k in np.flatnonzero(tr.valid[a])]
        chosen = [picks[int(i)] for i in rng.choice(len(picks), size=min(60, len(picks)), replace=False)]
        for a, k in chosen:
            xy = tr.xy()[a]
            future = helper_window(tr.timestamps_us, tr.valid[a], xy, k, 6.0, +1)
            queries.append(
                {
                    "instance": str(tr.ids[a]),
                    "sample": samples[k],
                    "future": future,
                    "future_local": devkit_agent_frame(np.asarray(future).reshape(-1, 2), xy[k], float(tr.yaw[a, k])),
                    "past": helper_window(tr.timestamps_us, tr.valid[a], xy, k, 2.0, -1),
                    "speed": backward_speed(tr.timestamps_us, tr.valid[a], xy, k),
                }
            )
    splits: dict[str, list[str]] = {"train": [], "train_val": [], "val": []}
    for sc in world.scenes:
        splits[sc.split].extend(prediction[sc.name])
    return {
        "map_name": net.map_name,
        "lanes": lanes,
        "layer_counts": {
            "lane": sum(not lane.is_connector for lane in net.lanes),
            "lane_connector": sum(lane.is_connector for lane in net.lanes),
            "stop_line": len(net.stop_lines),
            "traffic_light": len(net.lights),
            "ped_crossing": len(net.crossings),
            "road_segment": len(net.roads) + len(net.junctions),
            "carpark_area": len(net.carparks),
        },
        "queries": queries,
        "splits": splits,
        "num_scenes": len(world.scenes),
        "num_annotations": int(
            sum((s.scene.tracks.valid & ~s.scene.tracks.is_ego[:, None]).sum() for s in world.scenes)
        ),
    }


def hex_sample(world: World, scene_index: int, k: int) -> str:
    from goalnet_data.sources.synthetic.world import hex_token

    return hex_token(world.config.seed, "sample", scene_index, k)


@pytest.mark.slow
@pytest.mark.parametrize("style", [CityStyle.GRID, CityStyle.ORGANIC])
def test_devkit_reads_what_the_generator_intended(tmp_path: Path, style: CityStyle) -> None:
    py = devkit_python()
    if py is None:
        pytest.skip("nuscenes-devkit venv absent: run scripts/ci-devkit-venv.sh (or set GOALNET_DEVKIT_PYTHON)")
    config = WorldConfig(style=style, num_scenes=3, seed=11)
    root = tmp_path / "ds"
    write_nuscenes(config, root, version="mini")
    world = generate_world(config)
    prediction = json.loads((root / "maps/prediction/prediction_scenes.json").read_text())
    # the prediction entries are moving vehicles of the challenge categories with a full 6 s future
    for sc in world.scenes:
        ids = {str(i): a for a, i in enumerate(sc.scene.tracks.ids)}
        for entry in prediction[sc.name]:
            a = ids[entry.split("_")[0]]
            assert AgentCategory(int(sc.scene.tracks.category[a])) in PREDICTION_CATEGORIES
    assert sum(len(v) for v in prediction.values()) > 0
    expected = expected_of(world, prediction, np.random.default_rng(0))
    exp_path, rep_path = tmp_path / "expected.json", tmp_path / "report.json"
    exp_path.write_text(json.dumps(expected))
    proc = subprocess.run(
        [str(py), str(SCRIPT), str(root), "v1.0-mini", str(exp_path), str(rep_path)],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    report = json.loads(rep_path.read_text())
    assert report["errors"] == []
    assert report["lanes_checked"] == len(world.network.lanes)
    assert report["lanes_bit_exact"] == len(world.network.lanes)
    assert report["future_points"] > 0 and report["past_points"] > 0
    assert report["num_scenes"] == 3
