"""A build never deletes or overwrites what it did not write, locks its --out, survives a full disk, follows the
umask, and refuses to publish an empty dataset."""

from __future__ import annotations

import errno
import os
import signal
import stat
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from goalnet_data.pipeline.build import BuildRefusedError, EmptyDatasetError, build_dataset
from goalnet_data.pipeline.config import BuildOptions, PipelineConfig
from goalnet_data.shards import io as shard_io
from goalnet_data.shards.manifest import read_manifest
from goalnet_data.shards.ownership import BuildLockedError, ForeignFilesError
from goalnet_data.shards.validate import validate_dataset
from goalnet_data.shards.writer import DatasetWriteError
from goalnet_data.testing import ToySource

SMALL = PipelineConfig(build=BuildOptions(shard_max_rows=150))
OTHER = PipelineConfig(build=BuildOptions(shard_max_rows=10_000))
SOURCE = ToySource(3)


def hashes(out: Path) -> list[str]:
    return [s.sha256 for s in read_manifest(out).shards]


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ref") / "ds"
    build_dataset(SOURCE, out, SMALL)
    return out


def test_layout_shards_hold_only_arrow_files(reference: Path) -> None:
    assert sorted(p.suffix for p in (reference / "shards").iterdir()) == [".arrow"] * len(hashes(reference))
    assert (reference / "_build" / "shard-00000.json").is_file() and (reference / "README.md").is_file()
    m = read_manifest(reference)
    assert set(m.files) == {s.path for s in m.shards} | {f"_build/shard-{i:05d}.json" for i in range(len(m.shards))} | {
        "README.md"
    }


def test_overwrite_refuses_foreign_files_and_never_deletes_them(reference: Path, tmp_path: Path) -> None:
    import shutil

    out = tmp_path / "ds"
    shutil.copytree(reference, out)
    user = out / "shards" / "my_important.txt"
    user.write_text("mine")
    with pytest.raises(ForeignFilesError, match=r"my_important\.txt"):
        build_dataset(SOURCE, out, OTHER, overwrite=True)
    assert user.read_text() == "mine" and validate_dataset(str(out))[1] == []  # nothing touched
    user.unlink()
    redone = build_dataset(SOURCE, out, OTHER, overwrite=True)
    assert redone.shards == 1 and validate_dataset(str(out))[1] == []
    assert sorted(p.name for p in (out / "shards").iterdir()) == ["shard-00000.arrow"]  # the old shards are gone


def test_user_files_named_like_shards_are_never_overwritten(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    (out / "shards").mkdir(parents=True)
    mine = out / "shards" / "shard-00000.arrow"
    mine.write_bytes(b"a user's file that happens to have this name")
    for overwrite in (False, True):
        with pytest.raises(ForeignFilesError, match=r"shard-00000\.arrow"):
            build_dataset(SOURCE, out, SMALL, overwrite=overwrite)
    assert mine.read_bytes().startswith(b"a user's file")
    (out / "README.md").write_text("my notes")
    mine.unlink()
    with pytest.raises(ForeignFilesError, match=r"README\.md"):
        build_dataset(SOURCE, out, SMALL)


def test_a_forged_files_list_cannot_delete_outside_the_build_folders(reference: Path, tmp_path: Path) -> None:
    import json
    import shutil

    out = tmp_path / "ds"
    shutil.copytree(reference, out)
    victim = tmp_path / "victim.txt"
    victim.write_text("keep")
    notes = out / "notes.txt"
    notes.write_text("keep")
    m = json.loads((out / "manifest.json").read_text())
    m["files"] += ["../victim.txt", "notes.txt", "/etc/hostname"]
    (out / "manifest.json").write_text(json.dumps(m))
    build_dataset(SOURCE, out, OTHER, overwrite=True)
    assert victim.read_text() == "keep" and notes.read_text() == "keep"


def _hold_lock(out: Path) -> subprocess.Popen[bytes]:
    code = (
        "import sys, time; from pathlib import Path; from goalnet_data.shards.ownership import BuildLock; "
        f"BuildLock(Path({str(out)!r})).acquire(); print('locked', flush=True); time.sleep(120)"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, cwd=Path(__file__).parents[2])
    assert proc.stdout is not None and proc.stdout.readline().strip() == b"locked"
    return proc


def test_a_second_build_is_refused_and_a_killed_builds_lock_taken_over(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    out = tmp_path / "ds"
    out.mkdir()
    holder = _hold_lock(out)
    try:
        with pytest.raises(BuildLockedError, match=rf"another build \(pid {holder.pid}\)"):
            build_dataset(SOURCE, out, SMALL)
        assert not (out / "manifest.json").exists()
    finally:
        holder.send_signal(signal.SIGKILL)  # kill -9: the lock file stays behind
        holder.wait(30)
    assert (out / "_build" / "lock").read_text().strip() == str(holder.pid)
    with caplog.at_level("WARNING"):
        result = build_dataset(SOURCE, out, SMALL)
    assert result.rows > 0 and f"stale lock of build pid {holder.pid}" in caplog.text
    assert validate_dataset(str(out))[1] == []


def test_out_that_is_a_file_is_refused(tmp_path: Path) -> None:
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(BuildRefusedError, match="not a directory"):
        build_dataset(SOURCE, f, SMALL)
    assert f.read_text() == "x"


def _no_temporaries(out: Path) -> list[Path]:
    return [p for p in out.rglob("*") if p.name.endswith(".tmp")]


def test_injected_full_disk_publishes_nothing_and_the_next_build_resumes(
    reference: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "ds"
    real_write = shard_io.ShardFileWriter._write
    calls = {"n": 0}

    def failing(self: shard_io.ShardFileWriter, table: object) -> None:
        if self.path.name >= "shard-00001.arrow":  # the first shard fits, the second does not
            calls["n"] += 1
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self._tmp))
        real_write(self, table)  # type: ignore[arg-type]

    monkeypatch.setattr(shard_io.ShardFileWriter, "_write", failing)
    with pytest.raises(DatasetWriteError, match="No space left on device") as info:
        build_dataset(SOURCE, out, SMALL)
    assert calls["n"] == 1 and "\n" not in str(info.value) and "resumes" in str(info.value)
    assert not (out / "manifest.json").exists() and not _no_temporaries(out)
    monkeypatch.undo()
    again = build_dataset(SOURCE, out, SMALL)
    assert again.resumed_shards == 1 and hashes(out) == hashes(reference)


@pytest.fixture
def tiny_tmpfs(tmp_path: Path) -> Iterator[Path]:
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=160k", "tmpfs", str(mnt)]).returncode:
        pytest.skip("needs root to mount a small tmpfs")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", str(mnt)], check=False)


def test_real_full_disk_on_a_small_tmpfs(reference: Path, tiny_tmpfs: Path) -> None:
    out = tiny_tmpfs / "ds"
    total = sum(s.bytes for s in read_manifest(reference).shards)
    assert total > 160 * 1024, "the reference must not fit the tmpfs"
    with pytest.raises(DatasetWriteError, match="No space left on device"):
        build_dataset(SOURCE, out, SMALL)
    assert not (out / "manifest.json").exists() and not _no_temporaries(out)
    written = len(list((out / "_build").glob("shard-*.json")))
    subprocess.run(["mount", "-o", "remount,size=8m", str(tiny_tmpfs)], check=True)
    again = build_dataset(SOURCE, out, SMALL)
    assert again.resumed_shards == written and hashes(out) == hashes(reference)


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_file_modes_follow_the_umask(tmp_path: Path, umask: int) -> None:
    old = os.umask(umask)
    try:
        out = tmp_path / "ds"
        build_dataset(ToySource(1), out, SMALL)
    finally:
        os.umask(old)
    files = [p for p in out.rglob("*") if p.is_file()]
    assert {p.relative_to(out).as_posix() for p in files} >= {"manifest.json", "README.md", "shards/shard-00000.arrow"}
    for p in files:
        assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~umask, p
    for d in [out, *(p for p in out.rglob("*") if p.is_dir())]:
        assert stat.S_IMODE(d.stat().st_mode) == 0o777 & ~umask, d


def test_empty_build_is_an_error_with_reasons(tmp_path: Path) -> None:
    src = ToySource(2, broken=(0, 1))
    reasons = r"0 rows \(2 of 2 input\(s\) skipped: 2 x field tracks: deliberately broken"
    with pytest.raises(EmptyDatasetError, match=reasons):
        build_dataset(src, tmp_path / "e", SMALL)
    assert not (tmp_path / "e" / "manifest.json").exists()
    result = build_dataset(src, tmp_path / "e", SMALL, allow_empty=True)
    assert result.rows == 0 and len(result.skipped) == 2
    assert validate_dataset(str(tmp_path / "e"))[1] == []


def test_lock_is_released_after_a_failed_build(tmp_path: Path) -> None:
    with pytest.raises(EmptyDatasetError):
        build_dataset(ToySource(1, broken=(0,)), tmp_path / "e", SMALL)
    t0 = time.perf_counter()
    assert build_dataset(ToySource(1), tmp_path / "e", SMALL).rows > 0
    assert time.perf_counter() - t0 < 60


def test_planted_symlinks_are_never_followed(tmp_path: Path) -> None:
    target = tmp_path / "precious.txt"
    target.write_text("keep")
    for name in ("lock", "journal.jsonl"):
        out = tmp_path / f"ds-{name}"
        (out / "_build").mkdir(parents=True)
        (out / "_build" / name).symlink_to(target)
        with pytest.raises(ForeignFilesError, match=name.replace(".", r"\.")):
            build_dataset(SOURCE, out, SMALL)
        assert target.read_text() == "keep"


def test_two_real_builds_into_one_out(tmp_path: Path) -> None:
    out = tmp_path / "ds"
    code = (
        "import time\nfrom goalnet_data.testing import ToySource\n"
        "from goalnet_data.pipeline.build import build_dataset\n"
        "from goalnet_data.pipeline.config import BuildOptions, PipelineConfig\n"
        "class Slow(ToySource):\n"
        "    def load(self, key):\n"
        "        time.sleep(1.0)\n"
        "        return super().load(key)\n"
        f"build_dataset(Slow(3), {str(out)!r}, PipelineConfig(build=BuildOptions(shard_max_rows=150)))\n"
    )
    first = subprocess.Popen([sys.executable, "-c", code], cwd=Path(__file__).parents[2], stderr=subprocess.PIPE)
    lock = out / "_build" / "lock"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not (lock.is_file() and lock.read_text().strip()):
        time.sleep(0.05)
    try:
        with pytest.raises(BuildLockedError, match=rf"pid {first.pid}"):
            build_dataset(SOURCE, out, SMALL)
    finally:
        _, err = first.communicate(timeout=300)
    assert first.returncode == 0, err.decode()[-2000:]
    assert build_dataset(SOURCE, out, SMALL).up_to_date  # the first build finished unharmed
    assert validate_dataset(str(out))[1] == []
