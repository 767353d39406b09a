"""Seeded mutation fuzzing of --source womd (self-contained: builds its own small Scenario records).

Each case damages a TFRecord file of two records: the framing (lengths, CRCs, truncation, garbage), the
serialized message bytes (re-framed with valid CRCs so that they reach the decoder), or the message fields
(hostile values: NaN, huge, negative indices, mismatched lengths). Every record then goes through the build's
per-scene step (:func:`goalnet_data.pipeline.build._process`). Allowed: the scene builds, or it is refused with
a one-line typed error naming the file. A longer run: ``python tests/fuzz/test_fuzz_womd.py 5000``.
"""

from __future__ import annotations

import random
import struct
import sys
from pathlib import Path
from typing import Any

import pytest

from goalnet_data.pipeline import build as B
from goalnet_data.pipeline.config import PipelineConfig
from goalnet_data.sources.womd.build_source import WomdSource
from goalnet_data.sources.womd.messages import CLASSES
from goalnet_data.sources.womd.tfrecord import frame

CASES = 320
STEPS = 31
HOSTILE_F: tuple[float, ...] = (float("nan"), float("inf"), -float("inf"), 1e308, -1e308, 0.0, -0.0, 1e9, -5.0)
HOSTILE_I: tuple[int, ...] = (-1, 0, 1, 2**31 - 1, -(2**31), 99, 10**6)


def clean_scenario(sid: str) -> Any:
    msg = CLASSES["Scenario"]()
    msg.scenario_id = sid
    msg.timestamps_seconds.extend(0.1 * k for k in range(STEPS))
    msg.current_time_index = 10
    msg.sdc_track_index = 0
    for tid, otype, x0, v in ((1, 1, 0.0, 5.0), (2, 1, 20.0, 8.0), (3, 2, 30.0, 1.0), (4, 3, 5.0, 4.0)):
        tr = msg.tracks.add(id=tid, object_type=otype)
        for k in range(STEPS):
            tr.states.add(center_x=x0 + v * 0.1 * k, center_y=0.0, length=4.0, width=2.0, heading=0.0, valid=k != 7)
    msg.tracks_to_predict.add(track_index=1)
    for fid, x0, exits in ((10, 0.0, [11]), (11, 60.0, [])):
        f = msg.map_features.add(id=fid)
        f.lane.type = 2
        for i in range(7):
            f.lane.polyline.add(x=x0 + 10.0 * i, y=0.0)
        f.lane.exit_lanes.extend(exits)
    s = msg.map_features.add(id=20)
    s.stop_sign.lane.append(11)
    s.stop_sign.position.x, s.stop_sign.position.y = 60.0, -2.0
    for k in range(STEPS):
        ls = msg.dynamic_map_states.add().lane_states.add(lane=11, state=4 if k < 15 else 6)
        ls.stop_point.x = 60.0
    return msg


def _numeric_fields(msg: Any, path: str = "") -> list[tuple[Any, Any, str]]:
    """(message, field descriptor, label) of every set scalar field, recursively."""
    out = []
    for fd, value in msg.ListFields():
        label = f"{path}.{fd.name}"
        if fd.type == fd.TYPE_MESSAGE:
            items = value if fd.is_repeated else [value]
            for i, sub in enumerate(items):
                out.extend(_numeric_fields(sub, f"{label}[{i}]"))
        elif not fd.is_repeated:
            out.append((msg, fd, label))
    return out


def mutate_fields(rng: random.Random, msg: Any) -> str:
    kind = rng.choice(["scalar", "scalar", "scalar", "repeated"])
    if kind == "repeated":
        choice = rng.choice(["states", "timestamps", "polyline", "predict", "dynamic"])
        if choice == "states":
            del msg.tracks[rng.randrange(4)].states[rng.randrange(STEPS) :]
        elif choice == "timestamps":
            del msg.timestamps_seconds[rng.randrange(STEPS) :]
        elif choice == "polyline":
            del msg.map_features[rng.randrange(2)].lane.polyline[rng.randrange(7) :]
        elif choice == "predict":
            msg.tracks_to_predict.add(track_index=rng.choice(HOSTILE_I))
        else:
            for _ in range(rng.randint(1, 40)):
                msg.dynamic_map_states.add()
        return f"repeated {choice}"
    owner, fd, label = rng.choice(_numeric_fields(msg))
    if fd.type in (fd.TYPE_DOUBLE, fd.TYPE_FLOAT):
        value: Any = rng.choice(HOSTILE_F)
    elif fd.type == fd.TYPE_BOOL:
        value = rng.random() < 0.5
    elif fd.type == fd.TYPE_STRING:
        value = rng.choice(["", "x" * 500, "a\nb"])
    else:
        value = rng.choice(HOSTILE_I)
    setattr(owner, fd.name, value)
    return f"{label} = {value!r}"


def mutate_bytes(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    b = bytearray(data)
    kind = rng.choice(["flip", "truncate", "insert", "delete"])
    pos = rng.randrange(len(b))
    if kind == "flip":
        for _ in range(rng.randint(1, 6)):
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
    elif kind == "truncate":
        del b[pos:]
    elif kind == "insert":
        b[pos:pos] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 16)))
    else:
        del b[pos : pos + rng.randint(1, 16)]
    return bytes(b), f"message bytes {kind} at {pos}"


def mutate_framing(rng: random.Random, data: bytes) -> tuple[bytes, str]:
    b = bytearray(data)
    kind = rng.choice(["length", "length_crc", "data_crc", "truncate", "garbage", "huge"])
    if kind == "length":
        b[rng.randrange(8)] ^= 1 << rng.randrange(8)
    elif kind == "length_crc":
        b[8 + rng.randrange(4)] ^= 1 << rng.randrange(8)
    elif kind == "data_crc":
        b[-1 - rng.randrange(4)] ^= 1 << rng.randrange(8)
    elif kind == "truncate":
        del b[rng.randrange(len(b)) :]
    elif kind == "garbage":
        b += bytes(rng.randrange(256) for _ in range(rng.randint(1, 40)))
    else:
        head = struct.pack("<Q", rng.choice([2**40, 2**63 + 5, len(b) * 2]))
        from goalnet_data.sources.womd.crc32c import masked_crc32c

        b[:12] = head + struct.pack("<I", masked_crc32c(head))
    return bytes(b), f"framing {kind}"


def run_case(root: Path, seed: int) -> list[str]:
    """Write the damaged file and run every record through the build step: the outcomes."""
    rng = random.Random(seed)
    good, victim = clean_scenario("good"), clean_scenario("victim")
    target = rng.choice(["fields", "fields", "bytes", "framing"])
    if target == "fields":
        what = mutate_fields(rng, victim)
        data = frame(good.SerializeToString()) + frame(victim.SerializeToString())
    elif target == "bytes":
        raw, what = mutate_bytes(rng, victim.SerializeToString())
        data = frame(good.SerializeToString()) + frame(raw)
    else:
        framed, what = mutate_framing(rng, frame(victim.SerializeToString()))
        data = frame(good.SerializeToString()) + framed
    path = root / f"case-{seed}.tfrecord"
    path.write_bytes(data)
    source = WomdSource([path])
    outcomes = []
    for key in source.scene_keys():
        _, table, _, error, _ = B.process_scene(source, PipelineConfig(), key)
        if not error:
            assert table is not None
            outcomes.append("ok")
            continue
        assert "\n" not in error, (seed, what, error)
        assert error.startswith(("SourceFormatError: ", "MapError: ")), (seed, what, error)
        assert str(path) in error, (seed, what, error)
        outcomes.append("error")
    assert outcomes[0] == "ok", (seed, what)  # the good record before the damage always builds
    return outcomes


@pytest.mark.slow
def test_fuzz_womd(tmp_path: Path) -> None:
    seen = {"ok": 0, "error": 0}
    for seed in range(CASES):
        out = run_case(tmp_path, seed)
        for o in out[1:]:
            seen[o] += 1
    assert seen["error"] > CASES // 3 and seen["ok"] > 10, seen


def main(argv: list[str]) -> int:
    import tempfile
    from collections import Counter

    n = int(argv[0]) if argv else 2000
    seen: Counter[str] = Counter()
    with tempfile.TemporaryDirectory() as d:
        for seed in range(n):
            seen.update(run_case(Path(d), seed)[1:])
    print(dict(seen))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
