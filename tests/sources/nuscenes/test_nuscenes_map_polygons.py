"""nuScenes ped_crossing / drivable_area -> Scene polygons (hand-made maps; the real nuScenes-mini maps)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from map_context_reference import clip_polygon_reference

from goalnet_data.errors import InputLimitError, SourceFormatError
from goalnet_data.geometry.polygon import clip_polygon, points_in_polygon
from goalnet_data.limits import InputLimits
from goalnet_data.map_context import MapContextBuilder, MapContextConfig
from goalnet_data.sources.nuscenes.build_source import NuScenesSource
from goalnet_data.sources.nuscenes.map_expansion import load_map
from goalnet_data.sources.nuscenes.map_polygons import bridge_holes, load_polygons, tile_ring
from tests.sources.nuscenes.nuscenes_handmade import make_dataroot
from tests.sources.nuscenes.nuscenes_paths import REALDATA_MINI, has_realdata


def _square(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def _fill(ring: np.ndarray, size: int = 100) -> np.ndarray:
    img = np.zeros((size, size), np.uint8)
    cv2.fillPoly(img, [np.round(ring).astype(np.int32)], 1)
    return img


def _map_doc(nodes: dict[str, tuple[float, float]], polygons: list[dict[str, Any]], **layers: Any) -> dict[str, Any]:
    return {
        "node": [{"token": t, "x": x, "y": y} for t, (x, y) in nodes.items()],
        "polygon": polygons,
        **layers,
    }


def _nodes_of(prefix: str, ring: np.ndarray) -> dict[str, tuple[float, float]]:
    return {f"{prefix}{k}": (float(x), float(y)) for k, (x, y) in enumerate(ring)}


def test_bridged_holes_fill_the_exterior_minus_the_holes() -> None:
    ext = _square(10, 10, 90, 90)
    holes = [_square(20, 20, 40, 40), _square(60, 55, 80, 85), _square(45, 15, 55, 25)]
    ring = bridge_holes(ext, holes)
    assert len(ring) == len(ext) + sum(len(h) + 2 for h in holes)
    want = _fill(ext)
    for h in holes:
        want &= 1 - _fill(h)
    got = _fill(ring)
    # the fill rule's boundary pixels of the hole edges differ by at most one pixel ring
    assert np.abs(got.astype(int) - want).sum() <= sum(4 * 21 for _ in holes)
    assert got[30, 30] == 0 and got[70, 70] == 0 and got[50, 50] == 1 and got[12, 12] == 1
    assert got.sum() < _fill(ext).sum() - 0.8 * sum(int(np.prod(h.max(0) - h.min(0))) for h in holes)


def _inside(points: np.ndarray, rings: list[np.ndarray]) -> np.ndarray:
    """Even-odd inside any of the rings (chunked: the test is (P, V))."""
    out = np.zeros(len(points), dtype=bool)
    for r in rings:
        for k in range(0, len(points), 400):
            out[k : k + 400] |= points_in_polygon(points[k : k + 400], r)
    return out


def _exterior_minus_holes(points: np.ndarray, ext: np.ndarray, holes: list[np.ndarray]) -> np.ndarray:
    return _inside(points, [ext]) & ~_inside(points, holes) if holes else _inside(points, [ext])


def test_tiles_of_a_large_ring_with_holes_cover_what_the_ring_covers() -> None:
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    ext = np.stack([200 + 180 * np.cos(t), 150 + 36 * np.sin(3 * t) + 120 * np.sin(t)], axis=1)
    holes = [_square(100, 100, 150, 200), _square(250, 120, 300, 140)[::-1]]
    ring = bridge_holes(ext, holes)
    tiles = tile_ring(ring, 64.0, 0)  # cut by size only
    assert len(tiles) > 4 and max(len(p) for p in tiles) < len(ring)
    pts = np.random.default_rng(0).uniform([0, 0], [400, 320], (4000, 2))
    want = _exterior_minus_holes(pts, ext, holes)
    assert want.sum() > 1000 and (~want).sum() > 1000
    assert np.array_equal(_inside(pts, [ring]), want)
    assert np.array_equal(_inside(pts, tiles), want)
    assert max(float(np.ptp(p, axis=0).max()) for p in tiles) <= 64.0
    small = _square(0, 0, 50, 50)
    assert tile_ring(small, 64.0)[0] is small


def test_tiling_a_ring_spanning_the_coordinate_limit_is_bounded() -> None:
    t = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    ring = bridge_holes(np.stack([9e7 * np.cos(t), 9e7 * np.sin(t)], axis=1), [_square(-5, -5, 5, 5)])
    tiles = tile_ring(ring)  # a grid of 128 m cells would be 5e11 cells; halving stops at 64 vertices
    assert 1 < len(tiles) < 200 and all(len(p) >= 3 for p in tiles)
    pts = np.array([[0.0, 0.0], [20.0, 0.0], [1e7, 1e7], [9.5e7, 0.0]])
    assert _inside(pts, tiles).tolist() == [False, True, True, False]


def test_no_holes_or_degenerate_holes_leave_the_exterior_as_it_is() -> None:
    ext = _square(0, 0, 5, 5)
    assert np.array_equal(bridge_holes(ext, []), ext)
    assert np.array_equal(bridge_holes(ext, [np.zeros((2, 2))]), ext)


def test_clip_polygon_matches_the_one_vertex_at_a_time_loop() -> None:
    rng = np.random.default_rng(3)
    box = (-10.0, 30.0, -12.0, 12.0)
    for _ in range(200):
        poly = rng.normal(0, 25, (int(rng.integers(3, 40)), 2))
        got, want = clip_polygon(poly, box), clip_polygon_reference(poly, box)
        assert got.shape == want.shape and np.array_equal(got, want)


def test_load_polygons_crosswalks_and_multi_polygon_drivable_area(tmp_path: Path) -> None:
    cw, ext = _square(0, 0, 4, 10), _square(-50, -50, 50, 50)
    hole, ext2 = _square(-10, -10, 10, 10), _square(60, 0, 70, 5)
    nodes = {**_nodes_of("c", cw), **_nodes_of("e", ext), **_nodes_of("h", hole), **_nodes_of("f", ext2), "z": (1, 1)}
    polygons = [
        {"token": "P-cw", "exterior_node_tokens": [f"c{k}" for k in range(4)], "holes": []},
        {"token": "P-da", "exterior_node_tokens": [f"e{k}" for k in range(4)],
         "holes": [{"node_tokens": [f"h{k}" for k in range(4)]}, {"node_tokens": []}]},
        {"token": "P-da2", "exterior_node_tokens": [f"f{k}" for k in range(4)], "holes": []},
        {"token": "P-tiny", "exterior_node_tokens": ["z", "z"], "holes": []},
    ]  # fmt: skip
    doc = _map_doc(
        nodes,
        polygons,
        ped_crossing=[{"token": "PC", "polygon_token": "P-cw", "road_segment_token": ""},
                      {"token": "PC2", "polygon_token": "P-tiny", "road_segment_token": ""}],
        drivable_area=[{"token": "DA", "polygon_tokens": ["P-da", "P-da2"]}],
    )  # fmt: skip
    crosswalks, drivable = load_polygons(tmp_path / "m.json", doc, dict(nodes))
    assert len(crosswalks) == 1 and np.array_equal(crosswalks[0], cw)
    assert len(drivable) == 2
    assert len(drivable[0]) == 4 + 4 + 2 and np.array_equal(drivable[1], ext2)
    assert load_polygons(tmp_path / "m.json", {"node": [], "polygon": []}, {}) == ((), ())


@pytest.mark.parametrize(
    ("change", "field"),
    [
        (lambda d: d["ped_crossing"][0].update(polygon_token="nope"), "ped_crossing.polygon_token"),
        (lambda d: d["polygon"][0]["exterior_node_tokens"].append("nope"), "exterior_node_tokens"),
        (lambda d: d["polygon"][0].update(holes=[{"node_tokens": ["nope", "c0", "c1"]}]), "holes[0].node_tokens"),
        (lambda d: d["polygon"][0].update(holes="x"), "holes"),
        (lambda d: d.update(drivable_area={}), "drivable_area"),
    ],
)
def test_bad_polygon_records_name_file_record_and_field(tmp_path: Path, change: Any, field: str) -> None:
    cw = _square(0, 0, 4, 10)
    nodes = _nodes_of("c", cw)
    doc = _map_doc(
        nodes,
        [{"token": "P-cw", "exterior_node_tokens": [f"c{k}" for k in range(4)], "holes": []}],
        ped_crossing=[{"token": "PC", "polygon_token": "P-cw"}],
        drivable_area=[{"token": "DA", "polygon_tokens": ["P-cw"]}],
    )
    change(doc)
    with pytest.raises(SourceFormatError) as exc:
        load_polygons(tmp_path / "m.json", doc, nodes)
    assert "m.json" in str(exc.value) and field in str(exc.value)


def test_polygon_vertices_are_bounded_by_the_map_point_limit(tmp_path: Path) -> None:
    ring = np.stack([np.cos(np.linspace(0, 6, 50)), np.sin(np.linspace(0, 6, 50))], axis=1) * 10
    nodes = _nodes_of("n", ring)
    doc = _map_doc(
        nodes,
        [{"token": t, "exterior_node_tokens": list(nodes), "holes": []} for t in ("P1", "P2", "P3")],
        drivable_area=[{"token": "DA", "polygon_tokens": ["P1", "P2", "P3"]}],
    )  # three polygons on the same nodes: 150 vertices
    assert len(load_polygons(tmp_path / "m.json", doc, nodes, InputLimits(max_map_points=150))[1]) == 3
    with pytest.raises(InputLimitError):
        load_polygons(tmp_path / "m.json", doc, nodes, InputLimits(max_map_points=149))
    with pytest.raises(InputLimitError, match="polygon vertices"):  # one polygon over its own bound
        load_polygons(tmp_path / "m.json", doc, nodes, InputLimits(max_polygon_points=49))


def test_a_polygon_listed_twice_is_taken_once(tmp_path: Path) -> None:
    ring = _square(0, 0, 10, 10)
    nodes = _nodes_of("n", ring)
    doc = _map_doc(
        nodes,
        [{"token": "P", "exterior_node_tokens": list(nodes), "holes": []}],
        drivable_area=[{"token": "DA", "polygon_tokens": ["P", "P"]}, {"token": "DB", "polygon_tokens": ["P"]}],
    )  # twice would cancel under the even-odd fill
    drivable = load_polygons(tmp_path / "m.json", doc, nodes, InputLimits(max_map_points=4))[1]
    assert len(drivable) == 1 and np.array_equal(drivable[0], ring)


def test_a_hole_outside_its_exterior_is_dropped(tmp_path: Path) -> None:
    ext, inside, outside = _square(0, 0, 10, 10), _square(2, 2, 4, 4), _square(20, 20, 22, 22)
    nodes = {**_nodes_of("e", ext), **_nodes_of("i", inside), **_nodes_of("o", outside)}
    doc = _map_doc(
        nodes,
        [{"token": "P", "exterior_node_tokens": [f"e{k}" for k in range(4)],
          "holes": [{"node_tokens": [f"o{k}" for k in range(4)]}, {"node_tokens": [f"i{k}" for k in range(4)]}]}],
        drivable_area=[{"token": "DA", "polygon_tokens": ["P"]}],
    )  # fmt: skip
    (ring,) = load_polygons(tmp_path / "m.json", doc, nodes)[1]
    assert np.array_equal(ring, bridge_holes(ext, [inside]))  # the outside hole would have added area


def _comb(width: float, teeth: int) -> np.ndarray:
    """A simple ring: a spine at x in [0, 1] with ``teeth`` 1 m strips reaching to x = ``width``; every cut across
    the strips crosses 2 x teeth edges, so both halves keep about as many vertices as the ring."""
    pts = [(0.0, 0.0)]
    for k in range(teeth):
        y = 2.0 * k
        pts += [(width, y), (width, y + 1), (1.0, y + 1), (1.0, y + 2)]
    pts += [(0.0, 2.0 * teeth)]
    return np.array(pts, dtype=np.float64)


def test_tiling_work_is_bounded_for_a_ring_every_cut_crosses_many_times(tmp_path: Path) -> None:
    ring = _comb(131_072.0, 30)
    with pytest.raises(ValueError, match="more than 10000"):
        tile_ring(ring, max_work=10_000)
    nodes = _nodes_of("n", ring)
    doc = _map_doc(
        nodes,
        [{"token": "P", "exterior_node_tokens": list(nodes), "holes": []}],
        drivable_area=[{"token": "DA", "polygon_tokens": ["P"]}],
    )
    with pytest.raises(InputLimitError) as exc:
        load_polygons(tmp_path / "m.json", doc, nodes, InputLimits(max_map_points=50_000))
    assert "m.json" in str(exc.value) and "drivable_area" in str(exc.value)
    small = _comb(1_000.0, 30)  # the same shape over 1 km tiles within the bound
    assert sum(len(p) for p in tile_ring(small, max_work=50_000)) > len(small)


def test_hand_made_dataroot_scene_carries_the_map_polygons(tmp_path: Path) -> None:
    hm = make_dataroot(tmp_path / "ds")
    path = tmp_path / "ds" / "maps" / "expansion"
    name = next(path.glob("*.json")).stem
    doc = json.loads((path / f"{name}.json").read_text())
    doc["node"] += [{"token": f"pc{k}", "x": x, "y": y} for k, (x, y) in enumerate(_square(20, -6, 23, 6))]
    doc["polygon"].append({"token": "P-pc", "exterior_node_tokens": [f"pc{k}" for k in range(4)], "holes": []})
    doc["ped_crossing"] = [{"token": "PC", "polygon_token": "P-pc", "road_segment_token": ""}]
    (path / f"{name}.json").write_text(json.dumps(doc))
    md = load_map(tmp_path / "ds", name)
    assert len(md.crosswalks) == 1 and np.array_equal(md.crosswalks[0], _square(20, -6, 23, 6))
    assert len(md.drivable_areas) == len(doc["drivable_area"][0]["polygon_tokens"])
    src = NuScenesSource(tmp_path / "ds")
    scene = src.load(src.scene_keys()[0]).scene
    assert len(scene.crosswalks) == 1 and len(scene.drivable_areas) == len(md.drivable_areas)
    assert hm is not None


@pytest.mark.realdata
@pytest.mark.skipif(not has_realdata(), reason="nuScenes-mini realdata absent")
def test_real_nuscenes_mini_drivable_area_has_its_holes_and_reaches_the_map_context() -> None:
    doc = json.loads((REALDATA_MINI / "maps" / "expansion" / "singapore-onenorth.json").read_text())
    md = load_map(REALDATA_MINI, "singapore-onenorth")
    polys = {p["token"]: p for p in doc["polygon"]}
    tokens = doc["drivable_area"][0]["polygon_tokens"]
    assert len(md.drivable_areas) > len(tokens) and md.crosswalks == ()  # tiled; this copy has no ped_crossing
    nodes = {n["token"]: (n["x"], n["y"]) for n in doc["node"]}
    n_holes = 0
    for tok in tokens:
        p = polys[tok]
        ext = np.array([nodes[n] for n in p["exterior_node_tokens"]])
        holes = [np.array([nodes[n] for n in h["node_tokens"]]) for h in p["holes"] if len(h["node_tokens"]) >= 3]
        n_holes += len(holes)
    assert n_holes > 100
    # random points over the map: inside the tiles exactly where inside an exterior and outside its holes
    pts = np.random.default_rng(1).uniform([0, 0], [1600, 2030], (3000, 2))
    want = np.zeros(len(pts), dtype=bool)
    for tok in tokens:
        p = polys[tok]
        ext = np.array([nodes[n] for n in p["exterior_node_tokens"]])
        holes = [np.array([nodes[n] for n in h["node_tokens"]]) for h in p["holes"] if len(h["node_tokens"]) >= 3]
        if len(ext) >= 3:
            want |= _exterior_minus_holes(pts, ext, holes)
    got = np.zeros(len(pts), dtype=bool)
    for tile in md.drivable_areas:
        lo, hi = tile.min(axis=0), tile.max(axis=0)
        near = np.flatnonzero(((pts >= lo) & (pts <= hi)).all(axis=1))
        got[near] |= points_in_polygon(pts[near], tile)
    assert want.sum() > 100 and np.array_equal(got, want)
    exteriors = np.zeros(len(pts), dtype=bool)
    for tok in tokens:
        exteriors |= _inside(pts, [np.array([nodes[n] for n in polys[tok]["exterior_node_tokens"]])])
    assert exteriors.sum() > 1.1 * want.sum()  # the holes matter: without them far more would be drivable
    src = NuScenesSource(REALDATA_MINI, split="prediction:mini_val")
    ss = src.load(src.scene_keys()[0])
    scene = ss.scene
    assert scene.drivable_areas
    frame, agent = np.argwhere(ss.targets)[0]
    tr = scene.tracks
    pose = np.array([[tr.x[agent, frame], tr.y[agent, frame], tr.yaw[agent, frame]]])
    cols = MapContextBuilder(scene, MapContextConfig()).columns(pose, [int(tr.timestamps_us[frame])])
    kinds = cols["map_polygon_kind"].to_pylist()[0]
    assert kinds and set(kinds) == {1}  # drivable area around a real target vehicle
