"""The streaming JSON list reader: equality with json.load at every chunk size, errors, bounded memory."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from goalnet_data.errors import SourceFormatError
from goalnet_data.sources.nuscenes.annotations import _load_annotations_pass
from goalnet_data.sources.nuscenes.jsonstream import iter_json_list, load_json

RECORDS = [
    {"token": f"t{i}", "xy": [1.5 * i, -2e-7, 3], "s": 'a"b\\c\u00e9\u4e2d' * i, "n": 123456789, "b": i % 2 == 0}
    for i in range(60)
]


@pytest.mark.parametrize("indent", [None, 1])
@pytest.mark.parametrize("chunk", [1, 2, 3, 5, 7, 11, 64, 333, 1 << 20])
def test_equals_json_load_at_every_chunk_size(tmp_path: Path, chunk: int, indent: int | None) -> None:
    path = tmp_path / "t.json"
    path.write_text(json.dumps(RECORDS, indent=indent, ensure_ascii=False), encoding="utf-8")
    assert list(iter_json_list(path, chunk)) == RECORDS


def test_chunk_boundary_inside_a_record_and_inside_a_number(tmp_path: Path) -> None:
    path = tmp_path / "t.json"
    text = '[{"token": "abc", "x": 1234567.875}, 42, 1e-5, "s", null, true]'
    path.write_text(text)
    expected = json.loads(text)
    for chunk in range(1, len(text) + 2):  # every cut position falls inside some record
        assert list(iter_json_list(path, chunk)) == expected, chunk


def test_a_record_larger_than_the_chunk(tmp_path: Path) -> None:
    path = tmp_path / "t.json"
    big = [{"token": "x" * 10_000, "v": list(range(2000))}, {"token": "y"}]
    path.write_text(json.dumps(big))
    assert list(iter_json_list(path, 16)) == big


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.dictionaries(
            st.text(max_size=5),
            st.one_of(st.integers(), st.floats(allow_nan=False), st.text(max_size=8), st.lists(st.integers())),
        ),
        max_size=8,
    ),
    st.integers(1, 40),
)
def test_property_equals_json_loads(tmp_path_factory: pytest.TempPathFactory, value: list[object], chunk: int) -> None:
    path = tmp_path_factory.mktemp("j") / "t.json"
    path.write_text(json.dumps(value))
    assert list(iter_json_list(path, chunk)) == value


@pytest.mark.parametrize(
    ("text", "record", "problem"),
    [
        ('[{"a": 1}, {"a": }]', "#1", "malformed JSON"),
        ('[{"a": 1} {"a": 2}]', "#1", "expected ',' or ']'"),
        ('[{"a": 1}', "#1", "expected ',' or ']'"),
        ('[{"a": "unterminated}]', "#0", "Unterminated string"),
        ("[1, 2] x", "#2", "extra data"),
        ('{"a": 1}', "-", "expected a JSON list"),
        ("", "-", "expected a JSON list, found an empty file"),
    ],
)
@pytest.mark.parametrize("chunk", [1, 4, 1 << 20])
def test_malformed_json_names_the_record(tmp_path: Path, text: str, record: str, problem: str, chunk: int) -> None:
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(SourceFormatError) as info:
        list(iter_json_list(path, chunk))
    assert info.value.path == str(path)
    assert info.value.record == record
    assert problem in info.value.problem


def test_missing_file_and_bad_arguments(tmp_path: Path) -> None:
    with pytest.raises(SourceFormatError, match="cannot open"):
        list(iter_json_list(tmp_path / "nope.json"))
    with pytest.raises(ValueError, match="chunk_chars"):
        list(iter_json_list(tmp_path / "nope.json", 0))
    (tmp_path / "m.json").write_text('{"a": ')
    with pytest.raises(SourceFormatError, match="malformed JSON at line 1"):
        load_json(tmp_path / "m.json")


def _annotation_file(path: Path, n: int) -> None:
    with path.open("w") as fh:
        fh.write("[\n")
        for i in range(n):
            rec = {
                "token": f"{i:032x}", "sample_token": f"s{i // 300}", "instance_token": f"i{i % 300}",
                "visibility_token": "4", "attribute_tokens": ["a0"], "translation": [400.0 + i * 0.001, 1100.5, 1.0],
                "size": [1.9, 4.5, 1.6], "rotation": [0.98, 0.0, 0.0, -0.18], "num_lidar_pts": 5,
                "num_radar_pts": 0, "prev": f"{i - 1:032x}" if i else "", "next": f"{i + 1:032x}" if i + 1 < n else "",
            }  # fmt: skip
            fh.write(json.dumps(rec, indent=1) + (",\n" if i + 1 < n else "\n"))
        fh.write("]\n")


MEASURE = """
import json, sys
from pathlib import Path
from goalnet_data.sources.nuscenes.annotations import load_annotations as _load_annotations

def status(key):  # kB; VmHWM (peak) starts afresh at exec, unlike ru_maxrss, which keeps the forking parent's
    with open("/proc/self/status") as fh:
        return next(int(line.split()[1]) for line in fh if line.startswith(key))

path, mode, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
base = status("VmRSS")
if mode == "stream":
    table = _load_annotations(
        Path(path), 1 << 20, {f"s{k}": k for k in range(n // 300 + 1)}, {f"i{k}": k for k in range(300)}, {"a0": 0}
    )
    assert len(table) == n and table.next[0] == 1
else:
    with open(path) as fh:
        assert len(json.load(fh)) == n
print(base * 1024, status("VmHWM") * 1024)
"""


def _grown_bytes(path: Path, mode: str, n: int) -> int:
    out = subprocess.run([sys.executable, "-c", MEASURE, str(path), mode, str(n)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    base, peak = (int(v) for v in out.stdout.split())
    return peak - base


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs /proc (Linux) for resident sizes")
def test_streaming_peak_memory_is_a_fraction_of_json_load(tmp_path: Path) -> None:
    """Peak resident memory over the baseline, each run in a fresh process: streaming vs json.load.

    At this size (100k annotations, 43 MB) fixed costs (read buffer, the first huge pages of each column,
    about 30 MB) dominate, so the bound against the file size is loose; on a 992 MB file with 1.6 M
    annotations the stream peaks at 399 MiB RSS, json.load at 3.5 GiB.
    """
    n = 100_000
    path = tmp_path / "sample_annotation.json"
    _annotation_file(path, n)
    size = path.stat().st_size
    stream = _grown_bytes(path, "stream", n)
    loaded = _grown_bytes(path, "load", n)
    assert stream < size, (stream, size)
    assert stream < 0.25 * loaded, (stream, loaded)


def test_exact_link_pass_equals_the_hashed_pass(tmp_path: Path) -> None:
    path = tmp_path / "sample_annotation.json"
    n = 1000
    _annotation_file(path, n)
    args = (path, 4096, {f"s{k}": k for k in range(n // 300 + 1)}, {f"i{k}": k for k in range(300)}, {"a0": 0})
    hashed = _load_annotations_pass(*args, "hash")
    exact = _load_annotations_pass(*args, "exact")
    for field in ("token", "sample", "instance", "translation", "size", "rotation", "attributes", "prev", "next"):
        np.testing.assert_array_equal(getattr(hashed, field), getattr(exact, field))
    np.testing.assert_array_equal(exact.next[:-1], np.arange(1, n))
    rows = json.loads(path.read_text())
    rows[5]["next"] = "feed"
    path.write_text(json.dumps(rows))
    for links in ("hash", "exact"):
        with pytest.raises(SourceFormatError, match="field next: dangling token 'feed'"):
            _load_annotations_pass(*args, links)


# --- bulk decoding (one json.loads per chunk) against the one-record-at-a-time decoder (the oracle) ---------------


def _one_by_one(path: Path, chunk: int) -> list[object]:
    """iter_json_list with the bulk path switched off: every record through raw_decode (the old reader)."""
    from unittest import mock

    from goalnet_data.sources.nuscenes import jsonstream

    with mock.patch.object(jsonstream, "_decode_many", lambda buf: None):
        return list(iter_json_list(path, chunk))


def _error(path: Path, chunk: int, bulk: bool) -> tuple[str, str, str]:
    from unittest import mock

    from goalnet_data.sources.nuscenes import jsonstream

    with pytest.raises(SourceFormatError) as info:
        if bulk:
            list(iter_json_list(path, chunk))
        else:
            with mock.patch.object(jsonstream, "_decode_many", lambda buf: None):
                list(iter_json_list(path, chunk))
    return info.value.path, info.value.record, info.value.problem


ADVERSARIAL = [  # "}" followed by "," or "]" inside strings and nested values, where a cut would land
    {"token": "a},{", "s": "}, ", "t": "}]", "u": '"}, {"x": 1'},
    {"nested": {"deep": [{"k": "}"}, {"k": 2}], "e": {}}, "list": [{}, {}, []]},
    [{"a": 1}, {"b": "},"}],
    {"esc": 'q\\"},"', "uni": "\u00e9}\u4e2d,"},
    "}, {",
    12345678901234567890,
    {"n": 1e-7, "m": -0.0, "big": 1.7976931348623157e308},
    {},
    [],
]


@pytest.mark.parametrize("indent", [None, 2])
@pytest.mark.parametrize("chunk", [1, 3, 17, 64, 500, 1 << 20])
def test_bulk_decoding_equals_one_by_one_on_adversarial_records(tmp_path: Path, chunk: int, indent: int | None) -> None:
    rng = np.random.default_rng(chunk)
    records = [ADVERSARIAL[k] for k in rng.integers(0, len(ADVERSARIAL), 300)] + RECORDS
    path = tmp_path / "t.json"
    path.write_text(json.dumps(records, indent=indent, ensure_ascii=False), encoding="utf-8")
    got = list(iter_json_list(path, chunk))
    assert got == _one_by_one(path, chunk) == records


def test_bulk_decoding_is_used_and_bounded_by_the_chunk(tmp_path: Path) -> None:
    from goalnet_data.sources.nuscenes import jsonstream

    path = tmp_path / "t.json"
    records = [{"token": f"{i:032x}", "v": [i, i / 3]} for i in range(3000)]
    path.write_text(json.dumps(records, indent=1))
    sizes: list[int] = []
    real = jsonstream._decode_many

    def spy(buf: object) -> list[object] | None:
        out = real(buf)  # type: ignore[arg-type]
        sizes.append(len(out) if out is not None else 0)
        return out

    from unittest import mock

    with mock.patch.object(jsonstream, "_decode_many", spy):
        assert list(iter_json_list(path, 4096)) == records
    per_record = len(json.dumps(records[0], indent=1))
    assert sum(sizes) == len(records) and max(sizes) > 10  # decoded in bulk...
    assert max(sizes) <= 2 * 4096 // per_record + 2  # ... a chunk's worth at a time (memory stays bounded)


@pytest.mark.parametrize(
    "text",
    [
        '[{"a": 1}, {"a": 2}, {"a": }, {"a": 4}]',
        '[{"a": 1}, {"a": 2} {"a": 3}]',
        '[{"a": 1}, {"a": 2},, {"a": 3}]',
        '[{"a": 1}, {"a": "x}, {"b": 2}]',
        '[{"a": 1}, {"a": 2}, {"a": 3}] x',
        '[{"a": 1}, {"a": 2}, {"a": 3}',
        '[{"a": 1}, {"a": 2}, {"a": [1, 2}, {"a": 3}]',
        '[{"a": 1}, {"a": 2}, {"a": NaN}, {"a": tru}]',
        "[" + ", ".join(['{"a": 1}'] * 50) + ', {"a": ' + "[" * 5000 + "]" * 5000 + "}]",
    ],
)
@pytest.mark.parametrize("chunk", [1, 5, 40, 1 << 20])
def test_malformed_json_fails_with_the_same_one_line_error_as_one_by_one(tmp_path: Path, text: str, chunk: int) -> None:
    path = tmp_path / "bad.json"
    path.write_text(text)
    assert _error(path, chunk, bulk=True) == _error(path, chunk, bulk=False)
