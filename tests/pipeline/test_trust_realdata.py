"""Real recorded MCAP logs (../shared/realdata/mcap, non-commercial: never copied into the repo): the built
dataset verifies, validates, is read by pyarrow.dataset, and a flipped bit in it is refused."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from goalnet_data.cli import main as data_main
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.shards.manifest import read_manifest
from goalnet_data.shards.validate import validate_dataset
from goalnet_data.shards.verify import DatasetIntegrityError


def _realdata() -> Path | None:
    for parent in Path(__file__).resolve().parents:
        candidate = parent / "shared" / "realdata" / "mcap"
        if candidate.is_dir():
            return candidate
    return None


MCAP = _realdata()
pytestmark = [
    pytest.mark.realdata,
    pytest.mark.slow,
    pytest.mark.skipif(MCAP is None, reason="../shared/realdata/mcap is absent"),
]


def test_real_logs_build_verify_and_refuse_a_flipped_bit(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import pyarrow.dataset as pads

    out = tmp_path / "real"
    assert data_main(["build", "--source", "mcap", "--input", str(MCAP), "--out", str(out), "--workers", "1",
                      "--no-progress"]) == 0  # fmt: skip
    m = read_manifest(out)
    assert m.rows > 1000 and validate_dataset(str(out), expect_id=m.dataset_id)[1] == []
    assert [p.suffix for p in (out / "shards").iterdir()] == [".arrow"] * len(m.shards)
    assert pads.dataset(out / "shards", format="ipc").count_rows() == m.rows
    table = open_dataset(str(out)).read_all()
    assert table.num_rows == m.rows and len(set(table.column("scene_id").to_pylist())) == len(m.scene_ids)
    copy = tmp_path / "flipped"
    shutil.copytree(out, copy)
    shard = copy / m.shards[0].path
    data = bytearray(shard.read_bytes())
    data[len(data) // 2] ^= 0x04
    shard.write_bytes(bytes(data))
    with pytest.raises(DatasetIntegrityError, match=r"shard-00000\.arrow: field sha256"):
        open_dataset(str(copy)).verify_all()
    capsys.readouterr()
    assert data_main(["inspect", str(copy)]) == 1
    assert "sha256" in capsys.readouterr().err
