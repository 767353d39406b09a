import hashlib
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from goalnet_data.sources.synthetic import CityStyle, WorldConfig, generate_world, nuscenes_writer
from goalnet_data.sources.synthetic.nuscenes_writer import TABLES, OutputExistsError, write_nuscenes

HEX32 = re.compile(r"^[0-9a-f]{32}$")
MAP_KEYS = {
    "version", "canvas_edge", "node", "line", "polygon", "drivable_area", "road_segment", "road_block", "lane",
    "ped_crossing", "walkway", "stop_line", "carpark_area", "road_divider", "lane_divider", "traffic_light",
    "lane_connector", "arcline_path_3", "connectivity",
}
STOP_LINE_TYPES = {"PED_CROSSING", "TURN_STOP", "STOP_SIGN", "YIELD", "TRAFFIC_LIGHT"}
CONFIG = WorldConfig(style=CityStyle.ORGANIC, num_scenes=3, seed=3)


@pytest.fixture(scope="module")
def root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("w") / "ds"
    write_nuscenes(CONFIG, out, version="mini")
    return out


def load(root: Path, table: str) -> list[dict]:
    return json.loads((root / "v1.0-mini" / f"{table}.json").read_text())


def test_all_tables_and_map_files_exist(root: Path) -> None:
    for t in TABLES:
        assert isinstance(load(root, t), list)
    m = json.loads((root / "maps/expansion/singapore-onenorth.json").read_text())
    assert set(m) == MAP_KEYS and m["version"] == "1.3"
    (rec,) = load(root, "map")
    assert (root / rec["filename"]).is_file()
    assert (root / "maps/basemap/singapore-onenorth.png").read_bytes().startswith(b"\x89PNG")
    logs = load(root, "log")
    assert set(rec["log_tokens"]) == {lg["token"] for lg in logs}
    assert {lg["location"] for lg in logs} == {"singapore-onenorth"}


def test_sample_chains_and_timestamps(root: Path) -> None:
    samples = {s["token"]: s for s in load(root, "sample")}
    for scene in load(root, "scene"):
        tok, seen, last_ts = scene["first_sample_token"], 0, -1
        assert samples[tok]["prev"] == ""
        while tok:
            s = samples[tok]
            assert s["scene_token"] == scene["token"] and s["timestamp"] > last_ts
            if last_ts >= 0:
                assert abs(s["timestamp"] - last_ts - 500_000) < 10_000
            last_ts, seen, last = s["timestamp"], seen + 1, tok
            tok = s["next"]
        assert seen == scene["nbr_samples"] == 40 and last == scene["last_sample_token"]


def test_annotation_chains_per_instance(root: Path) -> None:
    anns = {a["token"]: a for a in load(root, "sample_annotation")}
    samples = {s["token"]: s for s in load(root, "sample")}
    pairs = {(a["sample_token"], a["instance_token"]) for a in anns.values()}
    assert len(pairs) == len(anns)
    for inst in load(root, "instance"):
        tok, n, last_ts = inst["first_annotation_token"], 0, -1
        assert anns[tok]["prev"] == ""
        scenes = set()
        while tok:
            a = anns[tok]
            assert a["instance_token"] == inst["token"] and HEX32.match(tok)
            ts = samples[a["sample_token"]]["timestamp"]
            assert ts > last_ts
            scenes.add(samples[a["sample_token"]]["scene_token"])
            last_ts, n, last = ts, n + 1, tok
            tok = a["next"]
        assert n == inst["nbr_annotations"] and last == inst["last_annotation_token"] and len(scenes) == 1


def test_annotations_match_the_world(root: Path) -> None:
    world = generate_world(CONFIG)
    anns = load(root, "sample_annotation")
    by_pair = {(a["instance_token"], a["sample_token"]): a for a in anns}
    sample_of = {}
    for sc in load(root, "scene"):
        sample_of[sc["name"]] = sc["first_sample_token"]
    n = 0
    for sc in world.scenes:
        tr = sc.scene.tracks
        assert not any(a["instance_token"] == str(tr.ids[tr.is_ego][0]) for a in anns)  # ego is never annotated
        from goalnet_data.sources.synthetic.world import hex_token

        for a in range(tr.num_agents):
            for k in np.flatnonzero(tr.valid[a] & ~tr.is_ego[a]):
                rec = by_pair[(str(tr.ids[a]), hex_token(CONFIG.seed, "sample", sc.index, int(k)))]
                assert rec["translation"][:2] == [tr.x[a, k], tr.y[a, k]]
                w, length, h = rec["size"]
                assert (w, length) == (tr.width[a, k], tr.length[a, k]) and h > 0
                qw, qx, qy, qz = rec["rotation"]
                assert math.isclose(qw * qw + qz * qz, 1.0) and qx == qy == 0.0
                assert math.isclose(2 * math.atan2(qz, qw), tr.yaw[a, k], abs_tol=1e-9) or math.isclose(
                    abs(2 * math.atan2(qz, qw) - tr.yaw[a, k]), 2 * math.pi, abs_tol=1e-9
                )
                n += 1
    assert n == len(anns)


def test_prediction_scenes_have_full_futures(root: Path) -> None:
    pred = json.loads((root / "maps/prediction/prediction_scenes.json").read_text())
    assert set(pred) == {s["name"] for s in load(root, "scene")}
    anns = {(a["instance_token"], a["sample_token"]): a for a in load(root, "sample_annotation")}
    by_token = {a["token"]: a for a in anns.values()}
    total = 0
    for entries in pred.values():
        for e in entries:
            inst, sample = e.split("_")
            a = anns[(inst, sample)]
            assert a["prev"] != ""
            for _ in range(12):
                a = by_token[a["next"]]
            total += 1
    assert total > 0


def test_map_expansion_records_are_consistent(root: Path) -> None:
    m = json.loads((root / "maps/expansion/singapore-onenorth.json").read_text())
    nodes = {n["token"] for n in m["node"]}
    polys = {p["token"] for p in m["polygon"]}
    lines = {ln["token"] for ln in m["line"]}
    for p in m["polygon"]:
        assert len(p["exterior_node_tokens"]) >= 3 and set(p["exterior_node_tokens"]) <= nodes
    for layer in ("road_segment", "road_block", "lane", "ped_crossing", "walkway", "stop_line", "carpark_area",
                  "lane_connector"):
        assert all(r["polygon_token"] in polys for r in m[layer]), layer
    assert all(r["line_token"] in lines for r in m["road_divider"] + m["lane_divider"] + m["traffic_light"])
    assert {s["stop_line_type"] for s in m["stop_line"]} <= STOP_LINE_TYPES
    flags = [r["is_intersection"] for r in m["road_segment"]]
    assert any(flags) and not all(flags)
    lanes = {r["token"] for r in m["lane"]} | {r["token"] for r in m["lane_connector"]}
    assert set(m["arcline_path_3"]) == lanes == set(m["connectivity"])
    for tok, c in m["connectivity"].items():
        for o in c["outgoing"]:
            assert tok in m["connectivity"][o]["incoming"]
    for paths in m["arcline_path_3"].values():
        for p in paths:
            assert p["shape"] in {"LSL", "LSR", "RSL", "RSR", "LRL", "RLR"} and len(p["segment_length"]) == 3


def test_same_seed_gives_byte_identical_output(tmp_path: Path, root: Path) -> None:
    other = tmp_path / "again"
    write_nuscenes(CONFIG, other, version="mini")

    def digest(base: Path) -> dict[str, str]:
        return {str(p.relative_to(base)): hashlib.sha256(p.read_bytes()).hexdigest()
                for p in sorted(base.rglob("*")) if p.is_file()}

    assert digest(other) == digest(root)
    from_world = tmp_path / "world"
    write_nuscenes(CONFIG, from_world, version="mini", world=generate_world(CONFIG))
    assert digest(from_world) == digest(root)
    with pytest.raises(ValueError, match="another config"):
        write_nuscenes(WorldConfig(num_scenes=1), tmp_path / "x", world=generate_world(CONFIG))
    changed = tmp_path / "seed4"
    write_nuscenes(WorldConfig(style=CityStyle.ORGANIC, num_scenes=3, seed=4), changed, version="mini")
    assert digest(changed)["v1.0-mini/sample_annotation.json"] != digest(root)["v1.0-mini/sample_annotation.json"]


def test_existing_output_is_refused_unless_overwrite(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    cfg = WorldConfig(num_scenes=1, seed=0)
    with pytest.raises(OutputExistsError, match="not empty"):
        write_nuscenes(cfg, out)
    assert (out / "keep.txt").exists()
    write_nuscenes(cfg, out, overwrite=True)
    assert not (out / "keep.txt").exists() and (out / "v1.0-trainval/scene.json").exists()
    empty = tmp_path / "empty"
    empty.mkdir()
    write_nuscenes(cfg, empty)  # an empty directory is fine
    with pytest.raises(ValueError, match="version"):
        write_nuscenes(cfg, tmp_path / "v", version="a/b")


def test_failure_leaves_nothing_behind(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def boom(*args: object, **kwargs: object):
        raise RuntimeError("simulated crash")
        yield  # pragma: no cover

    monkeypatch.setattr(nuscenes_writer, "iter_scenes", boom)
    with pytest.raises(RuntimeError, match="simulated crash"):
        write_nuscenes(WorldConfig(num_scenes=1), tmp_path / "ds")
    assert list(tmp_path.iterdir()) == []
