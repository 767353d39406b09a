from __future__ import annotations

import json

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
    with pytest.raises(SchemaVersionError, match=r"2\.0\.0 is not supported.*1\.0\.0"):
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
