"""Hostile MCAP logs are bounded: length fields, chunk sizes, lane maps and JSON depth are checked before anything
is allocated, the poisoned log is skipped and recorded, and the good log beside it builds in full."""

from __future__ import annotations

import copy
import json
import struct
import sys
from pathlib import Path
from typing import Any

import pytest

from goalnet_data.errors import InputLimitError, SourceFormatError
from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import BuildOptions, PipelineConfig
from goalnet_data.shards.manifest import read_manifest
from goalnet_data.sources.mcap import contract as C
from goalnet_data.sources.mcap.build_source import McapSource
from goalnet_data.sources.mcap.probe import probe_log
from goalnet_data.sources.mcap.reader import read_log

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mcap_logs import Log, moving_cars, straight_lanes, write_log

PIPE = PipelineConfig(build=BuildOptions(shard_max_rows=10_000))
MESSAGE, CHUNK = 0x05, 0x06


def top_records(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, opcode, length) of the top-level records after the magic, up to the footer."""
    out = []
    pos = 8
    while pos + 9 <= len(data) - 8:
        op = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        out.append((pos, op, length))
        if op == 0x02:  # footer
            break
        pos += 9 + length
    return out


def with_length(path: Path, opcode: int, length: int) -> None:
    """Rewrite the length field of the first top-level record with ``opcode``."""
    data = bytearray(path.read_bytes())
    offset = next(o for o, op, _ in top_records(bytes(data)) if op == opcode)
    struct.pack_into("<Q", data, offset + 1, length)
    path.write_bytes(bytes(data))


def good_log(path: Path, lanes: dict[str, Any] | None = None, **kw: Any) -> Path:
    return write_log(path, Log(snapshots=moving_cars(12), lane_map=lanes or straight_lanes()), **kw)


def build_pair(tmp_path: Path, bad: Path) -> tuple[Any, list[dict[str, str]]]:
    good = good_log(tmp_path / "good.mcap")
    ref = tmp_path / "ref"
    build_dataset(McapSource.from_inputs([good]), ref, PIPE)
    out = tmp_path / "out"
    result = build_dataset(McapSource.from_inputs([good, bad]), out, PIPE)
    assert result.rows == read_manifest(ref).rows > 0  # the good log is built in full
    assert [s["input"] for s in result.skipped] == ["bad"]
    return result, result.skipped


@pytest.mark.parametrize("length", [2**40, 2**63, 2**64 - 1])
@pytest.mark.parametrize(
    ("opcode", "kw"), [(MESSAGE, {"chunked": False, "summary": False}), (CHUNK, {"summary": False})]
)
def test_a_record_length_past_the_file_is_refused_before_reading(
    tmp_path: Path, length: int, opcode: int, kw: dict[str, Any]
) -> None:
    bad = good_log(tmp_path / "bad.mcap", **kw)
    with_length(bad, opcode, length)
    _, skipped = build_pair(tmp_path, bad)
    reason = skipped[0]["reason"]
    assert "\n" not in reason and str(bad) in reason and reason.startswith("InputLimitError")
    assert "bytes" in reason or "offset" in reason or "truncated" in reason


def test_a_chunk_claiming_a_huge_uncompressed_size_is_refused(tmp_path: Path) -> None:
    bad = good_log(tmp_path / "bad.mcap", summary=False)
    data = bytearray(bad.read_bytes())
    offset = next(o for o, op, _ in top_records(bytes(data)) if op == CHUNK)
    struct.pack_into("<Q", data, offset + 9 + 16, 2**45)  # after message_start_time, message_end_time
    bad.write_bytes(bytes(data))
    with pytest.raises(InputLimitError, match="uncompressed_size"):
        probe_log(bad)
    build_pair(tmp_path, bad)


def test_a_long_diagonal_lane_is_refused_by_the_lane_length_limit(tmp_path: Path) -> None:
    lanes = copy.deepcopy(straight_lanes())
    lanes["lanes"].append({"id": "far", "centerline": [[0.0, 0.0], [1e5, 1e5]], "successors": []})
    bad = good_log(tmp_path / "bad.mcap", lanes)
    _, skipped = build_pair(tmp_path, bad)
    assert "InputLimitError" in skipped[0]["reason"] and "lane length" in skipped[0]["reason"]


def test_most_lanes_one_point_builds_without_recursion(tmp_path: Path) -> None:
    lanes = copy.deepcopy(straight_lanes())
    n = 5000
    chain = [{"id": f"p{i}", "centerline": [[float(i), 50.0]], "successors": [f"p{i + 1}"]} for i in range(n)]
    chain.append({"id": f"p{n}", "centerline": [[0.0, 60.0], [10.0, 60.0]], "successors": ["p0"]})
    lanes["lanes"][0]["successors"] = ["c", "p0"]
    lanes["lanes"] += chain
    log = good_log(tmp_path / "chain.mcap", lanes)
    out = tmp_path / "out"
    result = build_dataset(McapSource.from_inputs([log]), out, PIPE)
    assert result.rows > 0 and not result.skipped


def test_a_deeply_nested_lane_map_is_a_typed_error(tmp_path: Path) -> None:
    text = json.dumps(straight_lanes())[:-1] + ', "extra": ' + "[" * 5000 + "0" + "]" * 5000 + "}"
    raw = (C.LANE_MAP_TOPIC, C.LANE_MAP_SCHEMA, "jsonschema", "json", text.encode())
    bad = write_log(tmp_path / "bad.mcap", Log(snapshots=moving_cars(12), extra=[raw]))
    with pytest.raises(InputLimitError, match="nested"):
        read_log(bad)
    _, skipped = build_pair(tmp_path, bad)
    assert "nested" in skipped[0]["reason"]


def test_bounded_log_allows_every_read_a_clean_file_needs(tmp_path: Path) -> None:
    for kw in ({}, {"summary": False}, {"chunked": False, "summary": False}, {"compression": "lz4"}):
        log = good_log(tmp_path / f"ok{len(kw)}.mcap", **kw)
        contents = read_log(log)
        assert contents.snapshots.num_entities == 24  # 2 cars x 12 snapshots
        assert json.dumps(contents.lane_map) == json.dumps(straight_lanes())


def test_a_truncated_log_is_still_a_format_error(tmp_path: Path) -> None:
    log = good_log(tmp_path / "cut.mcap", summary=False)
    log.write_bytes(log.read_bytes()[:300])
    with pytest.raises(SourceFormatError):
        read_log(log)


_CHILD = """
import json, resource, sys
from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import PipelineConfig
from goalnet_data.sources.mcap.build_source import McapSource
r = build_dataset(McapSource.from_inputs(sys.argv[2:]), sys.argv[1], PipelineConfig())
print(json.dumps({"rows": r.rows, "skipped": len(r.skipped),
                  "rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}))
"""


def _peak(out: Path, inputs: list[Path]) -> dict[str, int]:
    import subprocess

    repo = Path(__file__).resolve().parents[3]
    proc = subprocess.run(
        [sys.executable, "-c", _CHILD, str(out), *map(str, inputs)],
        capture_output=True, text=True, timeout=600, cwd=repo, env={"PYTHONPATH": str(repo), "PATH": "/usr/bin:/bin"},
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    res: dict[str, int] = json.loads(proc.stdout.strip().splitlines()[-1])
    return res


@pytest.mark.slow
def test_a_poisoned_log_keeps_peak_rss_within_1_5x_of_the_clean_build(tmp_path: Path) -> None:
    goods = [good_log(tmp_path / f"good{i}.mcap") for i in range(2)]
    clean = _peak(tmp_path / "clean", goods)
    poisons = []
    for k, length in enumerate((2**40,)):
        p = good_log(tmp_path / f"len{k}.mcap", chunked=False, summary=False)
        with_length(p, MESSAGE, length)
        poisons.append(p)
    lanes = copy.deepcopy(straight_lanes())
    lanes["lanes"].append({"id": "far", "centerline": [[0.0, 0.0], [1e5, 1e5]], "successors": []})
    poisons.append(good_log(tmp_path / "diagonal.mcap", lanes))
    for p in poisons:
        got = _peak(tmp_path / p.stem, [*goods, p])
        assert got["rows"] == clean["rows"] and got["skipped"] == 1
        assert got["rss"] <= 1.5 * clean["rss"], (p.stem, got, clean)


def test_a_log_too_large_for_dense_tracks_is_skipped(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from goalnet_data.limits import InputLimits
    from goalnet_data.sources.mcap import tracks

    monkeypatch.setattr(tracks, "DEFAULT_LIMITS", InputLimits(max_track_cells=30))
    small = write_log(tmp_path / "small.mcap", Log(snapshots=moving_cars(5), lane_map=straight_lanes()))  # 3 x 5
    big = good_log(tmp_path / "big.mcap")  # 3 x 12
    result = build_dataset(McapSource.from_inputs([small, big]), tmp_path / "out", PIPE)
    assert [s["input"] for s in result.skipped] == ["big"]
    assert "InputLimitError" in result.skipped[0]["reason"] and str(big) in result.skipped[0]["reason"]
    assert result.rows > 0
