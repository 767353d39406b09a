"""InputLimits and the JSON depth measure (an iterative, vectorized count checked against the obvious scan)."""

from __future__ import annotations

import json
import random
from typing import Any

import pytest

from goalnet_data.errors import InputLimitError
from goalnet_data.limits import InputLimits, check_at_most, json_depth, short


def _depth_oracle(text: str) -> int:
    """Character by character: skip strings (with escapes), count brackets."""
    depth = best = 0
    in_string = escaped = False
    for ch in text:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            best = max(best, depth)
        elif ch in "]}":
            depth -= 1
    return best


def _value(rng: random.Random, d: int) -> Any:
    r = rng.random()
    if d > 7 or r < 0.3:
        return rng.choice([1, "x", 'a"b', "c\\d", '\\"[', "[{", "\\\\", 'q\\\\"]', "\n]"])
    if r < 0.65:
        return [_value(rng, d + 1) for _ in range(rng.randint(0, 3))]
    return {rng.choice(["k", "[", '"', "\\"]) + str(i): _value(rng, d + 1) for i in range(rng.randint(0, 3))}


@pytest.mark.parametrize("seed", range(5))
def test_json_depth_equals_the_character_scan(seed: int) -> None:
    rng = random.Random(seed)
    for _ in range(300):
        text = json.dumps(_value(rng, 0))
        assert json_depth(text) == _depth_oracle(text), text


def test_json_depth_of_deep_and_flat_documents() -> None:
    assert json_depth("[" * 5000 + "]" * 5000) == 5000
    assert json_depth('{"a": "[[[[", "b": [1, [2]]}') == 3
    assert json_depth("") == 0 and json_depth("12") == 0


def test_limits_validate_and_violations_are_typed_one_line_errors() -> None:
    with pytest.raises(ValueError, match="max_lane_length_m"):
        InputLimits(max_lane_length_m=0)
    with pytest.raises(InputLimitError, match=r"lane length \(m\) 2e\+07 exceeds the limit 10000") as info:
        check_at_most(2e7, 1e4, "f.json", "L1", "segment_length", "lane length (m)")
    assert str(info.value).startswith("f.json: record L1: field segment_length:")
    with pytest.raises(InputLimitError):
        check_at_most(float("nan"), 1.0, "f", "r", "x", "value")
    assert len(short(list(range(10**5)))) < 100 and "\n" not in short("a\nb" * 1000)
