"""Datasets on an S3-compatible object store: build, read, verify, interrupted uploads, foreign objects.

The test starts a moto S3 server on 127.0.0.1 on a free port and stops it; skipped when moto is missing.
"""

from __future__ import annotations

import socket
from collections.abc import Iterator
from pathlib import Path

import pyarrow.fs as pafs
import pytest

from goalnet_data.cli import main as data_main
from goalnet_data.errors import GoalnetError
from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import BuildOptions, PipelineConfig
from goalnet_data.shards import publish as publish_mod
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.shards.manifest import ManifestError, read_manifest
from goalnet_data.shards.ownership import ForeignFilesError
from goalnet_data.shards.validate import validate_dataset
from goalnet_data.shards.verify import DatasetIntegrityError
from goalnet_data.testing import ToySource

SMALL = PipelineConfig(build=BuildOptions(shard_max_rows=150))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@pytest.fixture(scope="module")
def s3(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, pafs.S3FileSystem]]:
    server_mod = pytest.importorskip("moto.server")
    port = _free_port()
    server = server_mod.ThreadedMotoServer(ip_address="127.0.0.1", port=port, verbose=False)
    server.start()
    mp = pytest.MonkeyPatch()
    for key, value in (("AWS_ACCESS_KEY_ID", "testing"), ("AWS_SECRET_ACCESS_KEY", "testing"),
                       ("AWS_DEFAULT_REGION", "us-east-1")):  # fmt: skip
        mp.setenv(key, value)
    try:
        fs = pafs.S3FileSystem(
            endpoint_override=f"127.0.0.1:{port}", scheme="http", region="us-east-1", allow_bucket_creation=True
        )
        fs.create_dir("goalnet")
        yield f"endpoint_override=127.0.0.1:{port}&scheme=http&region=us-east-1", fs
    finally:
        server.stop()
        mp.undo()


@pytest.fixture(scope="module")
def local(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("uri-ref") / "ds"
    build_dataset(ToySource(2), out, SMALL)
    return out


def test_build_to_s3_reads_back_identical_and_verified(
    s3: tuple[str, pafs.S3FileSystem], local: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    query, fs = s3
    uri = f"s3://goalnet/datasets/toy?{query}"
    result = build_dataset(ToySource(2), uri, SMALL, stage_dir=tmp_path / "stage")
    ref = read_manifest(local)
    remote = open_dataset(uri)
    assert remote.manifest.dataset_id == ref.dataset_id and result.rows == ref.rows  # same bytes as a local build
    assert remote.read_all().equals(open_dataset(str(local)).read_all())
    assert validate_dataset(uri, expect_id=ref.dataset_id)[1] == []
    assert build_dataset(ToySource(2), uri, SMALL, stage_dir=tmp_path / "stage").up_to_date
    assert data_main(["inspect", uri]) == 0 and ref.dataset_id in capsys.readouterr().out
    # a flipped bit in the bucket is refused by every reader
    key = f"goalnet/datasets/toy/{ref.shards[0].path}"
    with fs.open_input_stream(key) as fh:
        data = bytearray(fh.read())
    data[len(data) // 2] ^= 1
    with fs.open_output_stream(key) as fh:
        fh.write(bytes(data))
    with pytest.raises(DatasetIntegrityError, match="sha256"):
        open_dataset(uri).verify_all()
    assert data_main(["validate", uri]) == 1 and "sha256" in capsys.readouterr().out


def test_interrupted_upload_is_never_visible_and_a_rerun_publishes(
    s3: tuple[str, pafs.S3FileSystem], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    query, _ = s3
    uri = f"s3://goalnet/datasets/cut?{query}"
    real = publish_mod._upload
    calls = {"n": 0}

    def flaky(location: object, src: Path, rel: str) -> None:
        calls["n"] += 1
        if calls["n"] == 2:
            raise OSError("connection reset by peer (injected)")
        real(location, src, rel)  # type: ignore[arg-type]

    monkeypatch.setattr(publish_mod, "_upload", flaky)
    with pytest.raises(GoalnetError, match=r"upload failed.*not visible"):
        build_dataset(ToySource(2), uri, SMALL, stage_dir=tmp_path / "stage")
    with pytest.raises(ManifestError, match="no manifest"):
        open_dataset(uri)
    monkeypatch.undo()
    result = build_dataset(ToySource(2), uri, SMALL, stage_dir=tmp_path / "stage")
    assert not result.up_to_date and validate_dataset(uri)[1] == []


def test_foreign_objects_are_refused_and_overwrite_removes_only_the_builds_own(
    s3: tuple[str, pafs.S3FileSystem], tmp_path: Path
) -> None:
    query, fs = s3
    uri = f"s3://goalnet/datasets/shared?{query}"
    build_dataset(ToySource(2), uri, SMALL, stage_dir=tmp_path / "stage")
    with fs.open_output_stream("goalnet/datasets/shared/shards/notes.txt") as fh:
        fh.write(b"mine")
    other = PipelineConfig(build=BuildOptions(shard_max_rows=10_000))
    with pytest.raises(GoalnetError, match="another config"):
        build_dataset(ToySource(2), uri, other, stage_dir=tmp_path / "stage")
    with pytest.raises(ForeignFilesError, match=r"notes\.txt"):
        build_dataset(ToySource(2), uri, other, overwrite=True, stage_dir=tmp_path / "stage")
    fs.delete_file("goalnet/datasets/shared/shards/notes.txt")
    build_dataset(ToySource(2), uri, other, overwrite=True, stage_dir=tmp_path / "stage")
    shards = fs.get_file_info(pafs.FileSelector("goalnet/datasets/shared/shards"))
    assert [Path(i.path).name for i in shards] == ["shard-00000.arrow"]  # the old build's second shard is gone
    assert validate_dataset(uri)[1] == []


def test_train_eval_render_and_stream_from_s3(s3: tuple[str, pafs.S3FileSystem], tmp_path: Path) -> None:
    pytest.importorskip("torch")
    from goalnet_model.cli import eval_main, train_main
    from goalnet_model.loader import Selection, ShardStream

    query, _ = s3
    uri = f"s3://goalnet/datasets/train?{query}"
    build_dataset(ToySource(2), uri, SMALL, stage_dir=tmp_path / "stage")
    m = open_dataset(uri).manifest
    assert sum(len(b) for b in ShardStream(uri, 64, Selection.TRAIN)) == m.train_eligible_rows
    assert train_main(["--shards", uri, "--out", str(tmp_path / "run"), "--model", "cv", "--quiet"]) == 0
    assert (tmp_path / "run" / "checkpoint.json").is_file()
    metrics = tmp_path / "metrics.json"
    assert eval_main(["--checkpoint", str(tmp_path / "run"), "--shards", uri, "--quiet", "--out", str(metrics)]) == 0
    import json

    assert json.loads(metrics.read_text())["metrics"]["all"]["count"] == m.eval_eligible_rows
    png = tmp_path / "r.png"
    assert data_main(["render", uri, "--sample", "toy-0-s8", "--out", str(png)]) == 0 and png.stat().st_size > 0
