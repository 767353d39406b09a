"""ShardFileWriter with a writer thread: the same bytes as writing in the caller, errors raised, nothing left."""

from __future__ import annotations

import errno
import os
import threading
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

from goalnet_data.shards.io import ShardFileWriter


def _table(n: int) -> pa.Table:
    rng = np.random.default_rng(n)
    values = pa.array(rng.normal(size=n * 8).astype(np.float32))
    return pa.table({"x": pa.array(np.arange(n)), "t": pa.FixedSizeListArray.from_arrays(values, 8)})


@pytest.mark.parametrize("cut", [[1000], [1, 64, 100, 135, 700], [63, 1, 236, 700]])
def test_background_writes_give_the_same_bytes(tmp_path: Path, cut: list[int]) -> None:
    table = _table(1000)
    files = {}
    for background in (False, True):
        path = tmp_path / f"{background}.arrow"
        w = ShardFileWriter(path, table.schema, 64, 3, background=background)
        start = 0
        for n in cut:
            w.add(table.slice(start, n))
            start += n
        assert w.close() == path.stat().st_size
        assert w.rows == 1000 and w.batches == 16
        files[background] = path.read_bytes()
    assert files[True] == files[False]
    assert pa.ipc.open_file(tmp_path / "True.arrow").read_all().equals(table)
    assert not list(tmp_path.glob("*.tmp"))
    assert not [t for t in threading.enumerate() if t.name.startswith("shard-writer")]


def test_a_write_error_on_the_writer_thread_is_raised_and_abort_cleans_up(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    table = _table(500)
    calls = {"n": 0}

    def full_disk(self: ShardFileWriter, t: pa.Table) -> None:
        calls["n"] += 1
        assert threading.current_thread().name.startswith("shard-writer")
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self.path))

    monkeypatch.setattr(ShardFileWriter, "_write", full_disk)
    w = ShardFileWriter(tmp_path / "s.arrow", table.schema, 64, 3, background=True)
    w.add(table.slice(0, 200))  # handed to the thread, which fails
    with pytest.raises(OSError, match="No space left"):
        w.add(table.slice(200, 200))  # the next hand-over waits for it and raises its error
    w.abort()
    assert calls["n"] == 1
    assert not list(tmp_path.iterdir())
    assert not [t for t in threading.enumerate() if t.name.startswith("shard-writer")]
    w2 = ShardFileWriter(tmp_path / "t.arrow", table.schema, 64, 3, background=True)
    w2.add(table)
    with pytest.raises(OSError, match="No space left"):
        w2.close()
    w2.abort()
    assert not list(tmp_path.iterdir())
