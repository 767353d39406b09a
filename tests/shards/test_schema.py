from __future__ import annotations

import json
import re

import pyarrow as pa
import pytest

from goalnet_data.errors import SchemaVersionError
from goalnet_data.shards import schema as S
from goalnet_data.shards.schema_files import SCHEMAS_DIR, main, render


def test_schema_files_do_not_drift() -> None:
    assert main(["--check"]) == 0, "run: python -m goalnet_data.shards.schema_files"
    on_disk = json.loads((SCHEMAS_DIR / "actor_sample.schema.json").read_text())
    assert on_disk["fingerprint"] == S.fingerprint()
    assert [c["name"] for c in on_disk["columns"]] == [c.name for c in S.COLUMNS]


def test_drift_is_detected(tmp_path) -> None:  # type: ignore[no-untyped-def]
    (tmp_path / "actor_sample.schema.json").write_text(render("actor_sample.schema.json").replace("2 Hz", "3 Hz"))
    assert main(["--check", "--dir", str(tmp_path)]) == 1


def test_metadata_and_version_checks() -> None:
    schema = S.arrow_schema()
    meta = S.read_metadata(schema, "x")
    assert meta["version"] == S.SCHEMA_VERSION and meta["fingerprint"] == S.fingerprint()
    with pytest.raises(SchemaVersionError, match="not a goalnet shard"):
        S.read_metadata(pa.schema([("a", pa.int32())]), "x")
    with pytest.raises(SchemaVersionError, match=r"2\.0\.0 is not supported.*" + re.escape(S.SCHEMA_VERSION)):
        S.check_version(S.SCHEMA_NAME, "2.0.0", "x")
    S.check_version(S.SCHEMA_NAME, "1.7.0", "x")  # newer minor: accepted
    with pytest.raises(SchemaVersionError, match="is not"):
        S.check_version("other.schema", "1.0.0", "x")


def test_fingerprint_changes_with_columns() -> None:
    before = S.fingerprint()
    cols = S.COLUMNS
    try:
        S.COLUMNS = (*cols, S.Column("extra", pa.int8(), "x"))  # type: ignore[misc]
        assert S.fingerprint() != before
    finally:
        S.COLUMNS = cols  # type: ignore[misc]


def test_shard_writer_batches_do_not_depend_on_how_rows_arrive(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from goalnet_data.shards.io import ShardFileWriter

    schema = pa.schema([("x", pa.int64())])
    table = pa.table({"x": list(range(300))}, schema=schema)
    outs = []
    for cut in ([300], [1, 64, 100, 135], [63, 1, 236]):
        w = ShardFileWriter(tmp_path / f"s{len(outs)}.arrow", schema, 64, 3)
        start = 0
        for n in cut:
            w.add(table.slice(start, n))
            start += n
        w.close()
        outs.append((tmp_path / f"s{len(outs)}.arrow").read_bytes())
        assert w.rows == 300 and w.batches == 5
    assert outs[0] == outs[1] == outs[2]
    reader = pa.ipc.open_file(tmp_path / "s0.arrow")
    assert [reader.get_batch(i).num_rows for i in range(reader.num_record_batches)] == [64, 64, 64, 64, 44]
    assert not list(tmp_path.glob("*.tmp"))
    w = ShardFileWriter(tmp_path / "aborted.arrow", schema, 64, 3)
    w.add(table)
    w.abort()
    assert not list(tmp_path.glob("*aborted*"))
