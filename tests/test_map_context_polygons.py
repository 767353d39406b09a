"""The map context's polygon columns: the batched clip equals the one-polygon clip; rows get what a loop gives."""

from __future__ import annotations

import dataclasses

import numpy as np
from map_context_reference import clip_polygon_reference

from goalnet_data.geometry.polygon import clip_polygons
from goalnet_data.map_context import MapContextBuilder, _to_actor, quantize
from goalnet_data.testing import toy_scene


def test_batched_clip_equals_clipping_each_polygon() -> None:
    rng = np.random.default_rng(5)
    polys = [rng.normal(0, 30, (int(rng.integers(3, 30)), 2)) for _ in range(300)]
    polys[7] = np.array([[100.0, 100.0], [101.0, 100.0], [100.0, 101.0]])  # outside: clips to nothing
    offsets = np.concatenate([[0], np.cumsum([len(p) for p in polys])])
    box = (-16.0, 40.0, -28.0, 28.0)
    verts, off = clip_polygons(np.concatenate(polys), offsets, box)
    assert len(off) == len(polys) + 1 and off[8] == off[7]
    for k, p in enumerate(polys):
        assert np.array_equal(verts[off[k] : off[k + 1]], clip_polygon_reference(p, box))


def test_polygon_columns_equal_a_per_row_loop() -> None:
    scene = toy_scene(seed=2)
    rng = np.random.default_rng(1)
    lo = np.array([scene.tracks.x[scene.tracks.valid].min(), scene.tracks.y[scene.tracks.valid].min()])
    hi = np.array([scene.tracks.x[scene.tracks.valid].max(), scene.tracks.y[scene.tracks.valid].max()])
    cws = [c + rng.uniform(lo, hi) for c in [rng.normal(0, 4, (6, 2)) for _ in range(40)]]
    areas = [rng.uniform(lo - 50, hi + 50, (int(rng.integers(3, 60)), 2)) for _ in range(10)]
    scene = dataclasses.replace(scene, crosswalks=tuple(cws), drivable_areas=tuple(areas))
    builder = MapContextBuilder(scene)
    poses = np.column_stack([rng.uniform(lo, hi, (50, 2)), rng.uniform(-np.pi, np.pi, 50)])
    cols = builder._polygon_columns(poses)
    got_xy, got_kind = cols["map_polygon_xy"].to_pylist(), cols["map_polygon_kind"].to_pylist()
    total = 0
    for r in range(len(poses)):
        want = []
        for kind, group in ((0, cws), (1, areas)):
            for p in group:
                c = clip_polygon_reference(_to_actor(p, np.broadcast_to(poses[r], (len(p), 3))), builder.box)
                if len(c) >= 3:
                    want.append((kind, quantize(c, builder.config)))
        # (crosswalks first, then drivable areas, scene order within each: the builder's polygon order)
        assert got_kind[r] == [k for k, _ in want]
        for g, (_, w) in zip(got_xy[r], want, strict=True):
            assert np.allclose(np.array(g, dtype=np.float32), w, atol=1.0 / 64)
        total += len(want)
    assert total > 20


def test_polygon_columns_do_not_depend_on_the_clip_chunk(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    from goalnet_data import map_context as M

    scene = toy_scene(seed=3)
    rng = np.random.default_rng(4)
    lo = np.array([scene.tracks.x[scene.tracks.valid].min(), scene.tracks.y[scene.tracks.valid].min()])
    hi = np.array([scene.tracks.x[scene.tracks.valid].max(), scene.tracks.y[scene.tracks.valid].max()])
    areas = [rng.uniform(lo - 30, hi + 30, (int(rng.integers(3, 40)), 2)) for _ in range(12)]
    scene = dataclasses.replace(scene, drivable_areas=tuple(areas))
    poses = np.column_stack([rng.uniform(lo, hi, (40, 2)), rng.uniform(-np.pi, np.pi, 40)])
    whole = MapContextBuilder(scene)._polygon_columns(poses)
    monkeypatch.setattr(M, "CLIP_CHUNK_VERTICES", 7)  # smaller than most polygons: one pair per chunk
    chunked = MapContextBuilder(scene)._polygon_columns(poses)
    assert whole["map_polygon_xy"].to_pylist() and all(whole[k].equals(chunked[k]) for k in whole)
