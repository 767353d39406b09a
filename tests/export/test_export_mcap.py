"""Foxglove export: read back with the mcap library (schemas, message counts, geometry), rebuild via --source mcap."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hand_rows import make_context, make_predictions, make_row, read_back

from goalnet_data.export.mcap import ACTOR_FRAME_PREFIX, TOPICS, write_rows_mcap
from goalnet_data.geometry.transforms import world_from_actor
from goalnet_data.sources.mcap import contract as C


def _two_samples() -> list[dict[str, Any]]:
    rows = []
    for k in range(2):
        t = 1_000_000 + k * 500_000
        for a, pose in enumerate([(100.0 + 4 * k, 50.0, 0.3), (140.0, 60.0 + 4 * k, 1.8)]):
            row = make_row(pose=pose, actor_id=f"actor-{a}", sample_id=f"s{k}")
            row["timestamp_us"] = t
            rows.append(row)
    return rows


def test_topics_schemas_counts_and_geometry(tmp_path: Path) -> None:
    rows = _two_samples()
    preds = {(r["sample_id"], r["actor_id"]): make_predictions() for r in rows}
    out = tmp_path / "x.mcap"
    summary = write_rows_mcap(rows[::-1], out, contexts=[None, None, None, make_context()], predictions=preds)
    assert summary.samples == 2 and summary.actors == 2 and summary.lane_map
    got = read_back(out)
    for topic in TOPICS.values():
        assert [s for _, s, _ in got[topic]] == [C.SCENE_UPDATE_SCHEMA] * 2, topic
    assert [s for _, s, _ in got[C.TF_TOPIC]] == [C.FRAME_TRANSFORM_SCHEMA] * 4
    assert len(got[C.LANE_MAP_TOPIC]) == 1 and got[C.LANE_MAP_TOPIC][0][1] == C.LANE_MAP_SCHEMA
    assert summary.messages[TOPICS["objects"]] == 2 and summary.messages[C.TF_TOPIC] == 4
    assert [t for t, _, _ in got[TOPICS["objects"]]] == [1_000_000_000, 1_500_000_000]

    for (t_ns, _, msg), k in zip(got[TOPICS["objects"]], range(2), strict=True):
        assert msg.deletions[0].type == 1  # a snapshot: delete all, then the actors
        mine = [r for r in rows if r["sample_id"] == f"s{k}"]
        assert [e.id for e in msg.entities] == [r["actor_id"] for r in mine]
        for ent, row in zip(msg.entities, mine, strict=True):
            x, y, yaw = row["world_from_actor"]
            cube = ent.cubes[0]
            assert (cube.pose.position.x, cube.pose.position.y) == pytest.approx((x, y))
            q = cube.pose.orientation
            assert 2 * np.arctan2(q.z, q.w) == pytest.approx(yaw)
            assert cube.size.x == pytest.approx(row["length_m"]) and cube.size.y == pytest.approx(row["width_m"])
            meta = {m.key: m.value for m in ent.metadata}
            assert meta == {"category": "vehicle.car", "parked": "false"}
            assert ent.timestamp.ToNanoseconds() == t_ns

    goals = got[TOPICS["goals"]][0][2].entities[0]
    row = rows[0]
    pose = np.array(row["world_from_actor"])
    assert len(goals.lines) == row["num_goals"]
    for line, path, valid in zip(goals.lines, row["goal_paths_xy"], row["goal_paths_valid"], strict=True):
        want = world_from_actor(np.array(path)[np.array(valid)][None], pose[None])[0]
        pts = np.array([[p.x, p.y] for p in line.points])
        np.testing.assert_allclose(pts, want, atol=1e-6)
    assert goals.lines[0].thickness > goals.lines[1].thickness  # the followed path is thicker
    assert goals.lines[0].color != goals.lines[1].color

    fut = got[TOPICS["future"]][0][2].entities[0].lines[0]
    assert len(fut.points) == 13  # the current position, then 12 future points
    hist = got[TOPICS["history"]][0][2].entities[0].lines[0]
    assert len(hist.points) == 5

    pred = got[TOPICS["predictions"]][0][2].entities[0]
    trajs, probs = make_predictions()
    assert len(pred.lines) == len(probs)
    assert [t.text for t in pred.texts] == ["1: 0.55", "2: 0.25", "3: 0.15", "4: 0.05"]
    end = world_from_actor(trajs[0][None], pose[None])[0][-1]
    assert (pred.texts[0].pose.position.x, pred.texts[0].pose.position.y) == pytest.approx(tuple(end))

    tf = got[C.TF_TOPIC][0][2]
    assert tf.parent_frame_id == C.WORLD_FRAME and tf.child_frame_id == ACTOR_FRAME_PREFIX + "actor-0"
    assert (tf.translation.x, tf.translation.y) == pytest.approx(tuple(pose[:2]))

    lane_map = got[C.LANE_MAP_TOPIC][0][2]
    import jsonschema

    jsonschema.validate(lane_map, C.lane_map_schema())
    lanes = {lane["id"]: lane for lane in lane_map["lanes"]}
    assert set(lanes) == {"lane-0", "lane-1", "lane-2"}
    ctx = make_context()
    first = world_from_actor(ctx.lane_xy[0].astype(np.float64)[None], np.array(rows[0]["world_from_actor"])[None])[0]
    np.testing.assert_allclose(np.array(lanes["lane-0"]["centerline"]), first, atol=1e-4)


def test_without_map_context_or_predictions(tmp_path: Path) -> None:
    out = tmp_path / "x.mcap"
    summary = write_rows_mcap(_two_samples(), out)
    got = read_back(out)
    assert not summary.lane_map
    assert C.LANE_MAP_TOPIC not in got and TOPICS["lanes"] not in got and TOPICS["predictions"] not in got
    assert len(got[TOPICS["objects"]]) == 2
    assert not list(tmp_path.glob(".*.tmp"))  # written atomically
    from mcap.reader import make_reader

    with open(out, "rb") as fh:
        meta = {m.name: m.metadata for m in make_reader(fh).iter_metadata()}
    assert meta[C.SCENE_INFO_METADATA] == {"location": "boston-seaport", "name": "scene-0001"}


def test_export_builds_again_through_source_mcap(tmp_path: Path) -> None:
    """A 12 s drive along a straight lane, exported with its map context, read back by the MCAP source."""
    from goalnet_data.pipeline.build import build_dataset
    from goalnet_data.pipeline.config import PipelineConfig
    from goalnet_data.shards.dataset import open_dataset
    from goalnet_data.sources.mcap.build_source import McapSource

    straight = [np.stack([np.linspace(-60, 260, 321), np.zeros(321)], axis=-1)]
    rows, contexts = [], []
    base = make_context()
    for k in range(25):
        for a, lateral in enumerate((0.0, 3.5)):
            x = 8.0 * 0.5 * k
            row = make_row(pose=(x, lateral, 0.0), paths=[p - [x, 0.0] for p in straight], followed=(True,),
                           actor_id=f"car-{a}", sample_id=f"s{k}", scene_id="drive")
            row["timestamp_us"] = 10_000_000 + 500_000 * k
            row["goal_lane_ids"] = [["L0"]] if a == 0 else [["L1"]]
            rows.append(row)
            lanes = (
                (np.stack([np.linspace(-60, 260, 33), np.zeros(33)], -1) - [x, lateral]).astype(np.float32),
                (np.stack([np.linspace(-60, 260, 33), np.full(33, 3.5)], -1) - [x, lateral]).astype(np.float32),
            )
            contexts.append(
                dataclasses.replace(
                    base,
                    lane_xy=lanes,
                    lane_ids=("L0", "L1"),
                    lane_type=np.zeros(2, np.int8),
                    lane_is_intersection=np.zeros(2, bool),
                    lane_light=np.zeros(2, np.int8),
                )
            )
    out = tmp_path / "drive.mcap"
    assert write_rows_mcap(rows, out, contexts=contexts).lane_map
    built = tmp_path / "rebuilt"
    build_dataset(McapSource.from_inputs([out]), built, PipelineConfig(), workers=1)
    table = open_dataset(str(built)).read_all()
    assert set(table.column("actor_id").to_pylist()) == {"car-0", "car-1"}
    by_key = {(r["timestamp_us"], r["actor_id"]): r for r in rows}
    got = table.to_pylist()
    assert len(got) >= 30
    for r in got:
        want = by_key[(r["timestamp_us"], r["actor_id"])]
        np.testing.assert_allclose(r["world_from_actor"], want["world_from_actor"], atol=1e-4)
        assert r["num_goals"] >= 1  # the exported lane map gives goals again
        if r["velocity_valid"]:
            assert r["speed_mps"] == pytest.approx(8.0, abs=0.05)
    assert sum(r["velocity_valid"] for r in got) > len(got) // 2


def test_overlapping_scenes_are_laid_out_one_after_the_other(tmp_path: Path) -> None:
    from goalnet_data.export.mcap import SCENE_GAP_US, scene_offsets_us

    rows = []
    for scene in ("b", "a"):
        for k in range(3):
            row = make_row(scene_id=scene, sample_id=f"{scene}{k}")
            row["timestamp_us"] = 1_000_000 + 500_000 * k  # both scenes at the same times
            rows.append(row)
    later = make_row(scene_id="c", sample_id="c0")
    later["timestamp_us"] = 60_000_000
    rows.append(later)
    offsets = scene_offsets_us(rows)
    assert offsets == {"a": 0, "b": 1_000_000 + SCENE_GAP_US, "c": 0}
    write_rows_mcap(rows, tmp_path / "x.mcap")
    objects = read_back(tmp_path / "x.mcap")[TOPICS["objects"]]
    times = [t for t, _, _ in objects]
    assert times == sorted(times) and len(set(times)) == 7
    assert times[3] - times[2] == (SCENE_GAP_US + 0) * 1000  # a ends at 2 s, b starts 1 s later
    for t, _, m in objects:
        assert m.entities[0].timestamp.ToNanoseconds() == t


def test_lane_pieces_from_many_windows_merge_into_one_centerline() -> None:
    from goalnet_data.export.mcap import merge_lane_pieces

    theta = np.linspace(0, np.pi, 181)
    lane = np.stack([50 * np.cos(theta), 50 * np.sin(theta)], axis=-1)[::-1]  # a half circle, 1 degree steps

    def pieces_in(lo: int, hi: int) -> np.ndarray:
        return lane[lo:hi]

    windows = [(60, 100), (10, 70), (90, 150), (20, 40), (140, 150)]  # overlapping windows along the lane
    rng = np.random.default_rng(0)
    for _ in range(5):
        order = rng.permutation(len(windows))
        merged = merge_lane_pieces([pieces_in(*windows[i]) for i in order])
        np.testing.assert_allclose(merged, lane[10:150], atol=1e-9)
    with_gap = merge_lane_pieces([lane[0:30], lane[100:120], lane[25:60]])  # 100..120 touches nothing: dropped
    np.testing.assert_allclose(with_gap, lane[0:60], atol=1e-9)
    assert merge_lane_pieces([lane[:1]]).shape == (0, 2)


def test_lane_map_merges_the_pieces_of_every_row(tmp_path: Path) -> None:
    from goalnet_data.export.mcap import lane_map_from_contexts

    lane = np.stack([np.linspace(0, 200, 201), np.zeros(201)], axis=-1)
    rows, contexts = [], []
    base = make_context()
    for k, x in enumerate((10.0, 60.0, 110.0)):  # each row sees lane L from x - 20 to x + 40
        row = make_row(pose=(x, 0.0, 0.0), sample_id=f"s{k}")
        row["goal_lane_ids"] = [["L", "M"]]
        rows.append(row)
        piece = (lane[int(x) - 10 : int(x) + 41] - [x, 0.0]).astype(np.float32)
        contexts.append(
            dataclasses.replace(
                base,
                lane_xy=(piece, piece[:3] + np.float32(0.0), (np.array([[1.0, 5.0], [3.0, 5.0]], np.float32))),
                lane_ids=("L", "L", "M"),
                lane_type=np.zeros(3, np.int8),
                lane_is_intersection=np.zeros(3, bool),
                lane_light=np.zeros(3, np.int8),
            )
        )
    msg = lane_map_from_contexts(rows, contexts)
    assert msg is not None
    lanes = {lane_["id"]: lane_ for lane_ in msg["lanes"]}
    np.testing.assert_allclose(np.array(lanes["L"]["centerline"]), lane[0:151], atol=1e-4)
    assert lanes["L"]["successors"] == ["M"] and lanes["M"]["successors"] == []
