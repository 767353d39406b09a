"""The reader on the real nuScenes v1.0-mini copy (../shared/realdata/nuscenes-mini; skipped when absent)."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from nuscenes_paths import REALDATA_MINI, has_realdata

from goalnet_data.sources.nuscenes import NuScenesReader, load_map

pytestmark = [
    pytest.mark.realdata,
    pytest.mark.skipif(not has_realdata(), reason=f"nuScenes-mini not found at {REALDATA_MINI}"),
]


@pytest.fixture(scope="module")
def reader() -> NuScenesReader:
    return NuScenesReader(REALDATA_MINI, "v1.0-mini")


def _table(name: str) -> list[dict[str, object]]:
    data: list[dict[str, object]] = json.loads((REALDATA_MINI / "v1.0-mini" / f"{name}.json").read_text())
    return data


def test_every_scene_loads_and_counts_match_the_tables(reader: NuScenesReader) -> None:
    scenes, samples, anns, instances = (_table(t) for t in ("scene", "sample", "sample_annotation", "instance"))
    assert (len(scenes), len(samples), len(anns), len(instances)) == (10, 404, 18389, 905)
    t0 = time.perf_counter()
    loaded = [reader.load_scene(info.token) for info in reader.scenes()]
    elapsed = time.perf_counter() - t0
    assert [ns.info.name for ns in loaded] == [s["name"] for s in scenes]
    assert [ns.scene.tracks.num_frames for ns in loaded] == [s["nbr_samples"] for s in scenes]
    assert sum(ns.scene.tracks.num_frames for ns in loaded) == len(samples)
    assert sum(int(ns.scene.tracks.valid.sum()) for ns in loaded) == len(anns)
    ids = [i for ns in loaded for i in ns.scene.tracks.ids.tolist()]
    assert len(ids) == len(set(ids)) == len(instances)  # instances never span scenes
    per_instance = {str(r["token"]): r["nbr_annotations"] for r in instances}
    for ns in loaded:
        tr = ns.scene.tracks
        assert not ns.has_ego  # the reconstructed mini has empty sensor tables
        for a, iid in enumerate(tr.ids.tolist()):
            assert int(tr.valid[a].sum()) == per_instance[iid]
        assert (np.diff(tr.timestamps_us) > 0).all()
        assert ns.sample_tokens[0] == reader.scene_info(ns.info.token).first_sample_token
    assert elapsed < 10.0, f"loading the 10 mini scenes took {elapsed:.2f} s"


def test_annotation_values_match_the_json(reader: NuScenesReader) -> None:
    anns = _table("sample_annotation")
    ns = reader.load_scene(reader.scenes()[0].token)
    tr = ns.scene.tracks
    row = {iid: a for a, iid in enumerate(tr.ids.tolist())}
    frame = {tok: f for f, tok in enumerate(ns.sample_tokens)}
    checked = 0
    for rec in anns:
        if rec["sample_token"] in frame:
            a, f = row[str(rec["instance_token"])], frame[str(rec["sample_token"])]
            tx, ty, _ = rec["translation"]  # type: ignore[misc]
            w, length, _ = rec["size"]  # type: ignore[misc]
            assert (tr.x[a, f], tr.y[a, f], tr.length[a, f], tr.width[a, f]) == (tx, ty, length, w)
            qw, _, _, qz = rec["rotation"]  # type: ignore[misc]
            assert tr.yaw[a, f] == pytest.approx(2 * np.arctan2(qz, qw), abs=1e-9)
            checked += 1
    assert checked == int(tr.valid.sum())


def test_prediction_split_sizes(reader: NuScenesReader) -> None:
    sizes = {s: sum(len(v) for v in reader.prediction_tokens(s).values()) for s in ("mini_train", "mini_val")}
    assert sizes == {"mini_train": 742, "mini_val": 61}  # 803 entries, issue #661
    assert len(reader.prediction_tokens("mini_train")) == 8
    assert [s.name for s in reader.scenes("mini_val")] == ["scene-0103", "scene-0916"]
    full = reader.prediction_tokens("train", present_only=False)
    assert len(full) > 400  # the challenge file covers 833 scenes; train is 500 of the 700 train scenes


def test_every_map_loads(reader: NuScenesReader) -> None:
    assert reader.map_names() == ("boston-seaport", "singapore-hollandvillage", "singapore-onenorth",
                                  "singapore-queenstown")  # fmt: skip
    counts = {}
    for name in reader.map_names():
        m = load_map(REALDATA_MINI, name)
        g = m.lanes
        assert len(g) == len(m.lane_tokens) + len(m.connector_tokens)
        assert g.repairs.dropped_lanes == ()
        np.testing.assert_array_equal(g.is_intersection[len(m.lane_tokens) :], True)
        assert not g.intersection_known[: len(m.lane_tokens)].any()  # no road segments in this copy
        counts[name] = (len(m.lane_tokens), len(m.connector_tokens))
    assert sum(c[0] for c in counts.values()) == 1230 and sum(c[1] for c in counts.values()) == 1524
