"""Verify on read and validate: every tampering is refused with one line naming the shard/manifest and the field."""

from __future__ import annotations

import threading
from pathlib import Path

import pytest
from dataset_tamper import CASES, Tamper, load, save, tampered_copy

from goalnet_data.errors import GoalnetError
from goalnet_data.pipeline.build import build_dataset
from goalnet_data.pipeline.config import BuildOptions, PipelineConfig
from goalnet_data.shards.dataset import open_dataset
from goalnet_data.shards.manifest import Manifest, ManifestError, parse_manifest, read_manifest
from goalnet_data.shards.storage import UnsafePathError, check_relative
from goalnet_data.shards.validate import validate_dataset
from goalnet_data.shards.verify import DatasetIntegrityError
from goalnet_data.testing import ToySource

SMALL = PipelineConfig(build=BuildOptions(shard_max_rows=150, record_batch_rows=32))


@pytest.fixture(scope="module")
def clean(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("verify") / "ds"
    build_dataset(ToySource(3), out, SMALL)
    return out


def _in_thread(fn: object, timeout: float = 60.0) -> object:
    """Run ``fn`` in a daemon thread: a reader that opened a FIFO would block forever instead of failing."""
    box: dict[str, object] = {}

    def run() -> None:
        try:
            box["value"] = fn()  # type: ignore[operator]
        except BaseException as exc:
            box["error"] = exc

    t = threading.Thread(target=run, daemon=True)
    t.start()
    t.join(timeout)
    assert not t.is_alive(), "the reader blocked: it opened a path outside the dataset root"
    if "error" in box:
        raise box["error"]  # type: ignore[misc]
    return box.get("value")


def test_clean_dataset_passes_and_reads(clean: Path) -> None:
    ds, problems = validate_dataset(str(clean))
    assert problems == [] and ds is not None
    m = read_manifest(clean)
    assert len(m.shards) >= 2 and m.rows == sum(s.rows for s in m.shards) > 0
    assert m.dataset_id == m.compute_id() and m.dataset_id.startswith("gds-")
    table = open_dataset(str(clean)).read_all()
    assert table.num_rows == m.rows
    # the manifest round-trips through its typed record exactly
    assert parse_manifest(m.to_json(), "x") == m


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_every_tampering_is_refused_by_validate_and_by_readers(clean: Path, tmp_path: Path, case: Tamper) -> None:
    ds_dir = tampered_copy(clean, tmp_path / "ds", case)
    _, problems = _in_thread(lambda: validate_dataset(str(ds_dir)))  # type: ignore[misc]
    assert problems, case.name
    assert any(case.mentions in p for p in problems), problems
    assert all("\n" not in p for p in problems)
    with pytest.raises(GoalnetError) as info:
        _in_thread(lambda: open_dataset(str(ds_dir)).verify_all())
    assert case.mentions in str(info.value) and "\n" not in str(info.value)


def test_fields_are_named_and_shards_named(clean: Path, tmp_path: Path) -> None:
    case = next(c for c in CASES if c.name == "one-record-batch")
    ds_dir = tampered_copy(clean, tmp_path / "ds", case)
    with pytest.raises(DatasetIntegrityError, match=r"shard-00000\.arrow: field record_batches: \d+ in the file"):
        open_dataset(str(ds_dir)).verify_all()
    # read_shard verifies that shard too, even without verify_all
    with pytest.raises(DatasetIntegrityError, match="record_batches"):
        open_dataset(str(ds_dir)).read_shard(0)


def test_no_verify_reads_a_tampered_count_but_never_a_path_outside(clean: Path, tmp_path: Path) -> None:
    wrong = tampered_copy(clean, tmp_path / "a", next(c for c in CASES if c.name == "wrong-total"))
    assert open_dataset(str(wrong), verify=False).read_all().num_rows == read_manifest(clean).rows
    outside = tampered_copy(clean, tmp_path / "b", next(c for c in CASES if c.name == "absolute-path"))
    with pytest.raises(UnsafePathError, match="absolute"):
        open_dataset(str(outside), verify=False).read_shard(0)


def test_verification_notices_a_file_changed_after_it_was_verified(clean: Path, tmp_path: Path) -> None:
    import os
    import shutil

    copy = tmp_path / "ds"
    shutil.copytree(clean, copy)
    open_dataset(str(copy)).verify_all()  # cached as verified
    shard = copy / load(copy)["shards"][0]["path"]
    data = bytearray(shard.read_bytes())
    data[len(data) // 3] ^= 0x01
    shard.write_bytes(bytes(data))
    st = shard.stat()
    os.utime(shard, ns=(st.st_atime_ns, st.st_mtime_ns + 1_000_000))
    with pytest.raises(DatasetIntegrityError, match="sha256"):
        open_dataset(str(copy)).verify_all()


@pytest.mark.parametrize(
    "rel",
    ["../x", "shards/../../x", "/abs", "C:/x", "s3://bucket/x", "shards//x", "shards/./x", ".hidden", "a\\b", ""],
)
def test_unsafe_relative_paths(rel: str) -> None:
    with pytest.raises(UnsafePathError):
        check_relative(rel, "m.json")


def test_expect_id(clean: Path) -> None:
    m = read_manifest(clean)
    assert validate_dataset(str(clean), expect_id=m.dataset_id)[1] == []
    problems = validate_dataset(str(clean), expect_id="gds-" + "0" * 32)[1]
    assert len(problems) == 1 and "dataset_id" in problems[0]


def test_manifest_fields_are_typed(clean: Path, tmp_path: Path) -> None:
    text = (clean / "manifest.json").read_text()
    m = parse_manifest(text, "m")
    assert isinstance(m, Manifest) and m.schema.name == "goalnet.actor_sample"
    assert m.train_eligible_rows == m.statistics["train_eligible_samples"]
    for n, (edit, field) in enumerate(
        (
            (lambda d: d["shards"][0].update(rows=-1), "rows"),
            (lambda d: d["shards"][0].update(rows=True), "rows"),
            (lambda d: d["shards"][0].pop("sha256"), "sha256"),
            (lambda d: d.update(shards={}), "shards"),
            (lambda d: d["shards"][0].update(scenes=[1, 2]), "scenes"),
            (lambda d: d.update(dataset_id=None), "dataset_id"),
            (lambda d: d["statistics"]["counters"].update(rows=1.5), "counters"),
        )
    ):
        copy = tmp_path / f"m-{n}"
        copy.mkdir()
        (copy / "manifest.json").write_text(text)
        d = load(copy)
        edit(d)
        save(copy, d)
        with pytest.raises(ManifestError, match=field):
            read_manifest(copy)
