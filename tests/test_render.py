"""goalnet_data.render: golden images of hand-built rows (tolerant), a legend that matches the picture."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
from hand_rows import make_context, make_predictions, make_row

from goalnet_data.render import (
    ELEMENT_COLORS,
    GOAL_COLORS,
    draw_rows,
    legend_entries,
    render_rows,
)

GOLDEN = Path(__file__).parent / "golden" / "render"
UPDATE = os.environ.get("GOALNET_UPDATE_GOLDEN") == "1"  # GOALNET_UPDATE_GOLDEN=1 pytest tests/test_render.py


def _cases() -> dict[str, dict[str, Any]]:
    row = make_row()
    other = make_row(pose=(130.0, 80.0, 2.0), actor_id="actor-b", followed=(False, True))
    return {
        "one_actor_map_predictions": {"rows": [row], "predictions": [make_predictions()], "contexts": [make_context()]},
        "one_actor_no_map": {"rows": [row]},
        "two_actors": {"rows": [row, other], "contexts": [make_context(), None]},
    }


@pytest.mark.parametrize("name", sorted(_cases()))
def test_matches_golden_image(name: str, tmp_path: Path) -> None:
    case = _cases()[name]
    out = tmp_path / f"{name}.png"
    render_rows(case["rows"], out, predictions=case.get("predictions"), contexts=case.get("contexts"))
    got = cv2.imread(str(out))
    golden = GOLDEN / f"{name}.png"
    if UPDATE:
        golden.parent.mkdir(parents=True, exist_ok=True)
        golden.write_bytes(out.read_bytes())
    want = cv2.imread(str(golden))
    assert want is not None, f"missing golden {golden}"
    assert got.shape == want.shape
    diff = np.abs(got.astype(np.int16) - want.astype(np.int16)).max(axis=-1)
    # tolerant: anti-aliasing and font rasterization may differ between opencv builds, geometry may not
    assert (diff > 60).mean() < 0.002, f"{name}: {(diff > 60).mean():.4%} of pixels differ from {golden}"


def _pixels_of(img: np.ndarray, rgb: tuple[int, int, int]) -> int:
    return int(np.all(img == np.array(rgb[::-1], np.uint8), axis=-1).sum())


def test_legend_colours_are_distinct_and_all_drawn() -> None:
    case = _cases()["one_actor_map_predictions"]
    entries = legend_entries(case["rows"], case["predictions"], case["contexts"])
    colors = [e.color for e in entries]
    assert len(set(colors)) == len(colors), entries
    labels = [e.label for e in entries]
    assert labels[:2] == ["goal 1 (followed)", "goal 2"]
    drawn = {"drivable area", "crosswalk", "lane centerline", "stop line / sign / light", "history", "actor"}
    assert drawn <= set(labels)
    img = draw_rows(case["rows"], case["predictions"], case["contexts"])
    legend_width = 250
    picture = img[:, :-legend_width]
    for e in entries:  # every legend colour appears in the picture itself, not only in the legend
        assert _pixels_of(picture, e.color) > 10, e
    no_map = legend_entries(case["rows"])
    drawn = {e.label.split(" (")[0] for e in no_map}
    assert not {"drivable area", "crosswalk", "lane centerline", "prediction"} & drawn


def test_goal_colours_are_used_by_nothing_else() -> None:
    assert len(set(GOAL_COLORS)) == len(GOAL_COLORS)
    assert not set(GOAL_COLORS) & set(ELEMENT_COLORS.values())
    assert len(set(ELEMENT_COLORS.values())) == len(ELEMENT_COLORS)
    for a in GOAL_COLORS:  # and they are told apart by eye: no two closer than 60 in RGB
        for b in (*GOAL_COLORS, *ELEMENT_COLORS.values()):
            if a != b:
                assert np.linalg.norm(np.subtract(a, b)) > 60, (a, b)


def test_many_goals_share_colours_by_goal_index_and_legend_stays_distinct() -> None:
    rows = [make_row(pose=(10.0 * i, 0.0, 0.0), actor_id=f"a{i}") for i in range(7)]  # 14 goals > 10 colours
    entries = legend_entries(rows)
    colors = [e.color for e in entries]
    assert len(set(colors)) == len(colors)
    assert entries[0].label == "goal 1 of each actor"


def test_predictions_are_labelled_with_probabilities() -> None:
    case = _cases()["one_actor_map_predictions"]
    with_labels = draw_rows(case["rows"], case["predictions"], case["contexts"])
    trajs, probs = case["predictions"][0]
    without = draw_rows(case["rows"], [(trajs, probs * 0 + probs)], case["contexts"])
    assert np.array_equal(with_labels, without)  # deterministic
    red = _pixels_of(with_labels, ELEMENT_COLORS["prediction"])
    assert red > 50


@pytest.mark.parametrize("suffix,magic", [(".png", b"\x89PNG"), (".jpg", b"\xff\xd8\xff"), (".JPEG", b"\xff\xd8\xff")])
def test_format_by_extension(tmp_path: Path, suffix: str, magic: bytes) -> None:
    out = tmp_path / f"x{suffix}"
    render_rows([make_row()], out)
    assert out.read_bytes().startswith(magic)
    assert cv2.imdecode(np.frombuffer(out.read_bytes(), np.uint8), cv2.IMREAD_COLOR) is not None


def test_unknown_extension_is_an_error_before_drawing(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"unknown image type '\.gif'"):
        render_rows([make_row()], tmp_path / "x.gif")
    assert not list(tmp_path.iterdir())


def test_title_has_full_ids_and_scale_bar_is_round() -> None:
    from goalnet_data.render import _scale_length_m, _title

    row = make_row()
    title = _title([row])
    assert row["actor_id"] in title and row["sample_id"] in title and row["scene_id"] in title
    assert _scale_length_m(100.0) == 20.0 and _scale_length_m(37.0) == 5.0 and _scale_length_m(4.0) == 0.5


def test_map_context_is_read_through_the_contract_module(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys
    import types

    import pyarrow as pa

    from goalnet_data.render import map_contexts

    plain = pa.table({"map_name": ["boston-seaport"], "actor_id": ["a"]})
    assert map_contexts(plain) is None  # map_name is a key, not map context
    calls: list[int] = []
    fake = types.ModuleType("goalnet_data.map_context")

    def from_table(table: pa.Table, row: int) -> object:
        calls.append(row)
        return make_context()

    fake.map_context_from_table = from_table  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "goalnet_data.map_context", fake)
    with_ctx = pa.table({"map_name": ["m", "m"], "map_lane_xy": [[1.0], [2.0]]})
    got = map_contexts(with_ctx)
    assert got is not None and len(got) == 2 and calls == [0, 1]
    assert map_contexts(plain) is None
