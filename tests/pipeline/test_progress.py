"""Progress (tqdm): live frames on a TTY, whole lines with rate and ETA elsewhere, nothing for short work."""

from __future__ import annotations

import io
import time

import pytest

from goalnet_data.pipeline import progress as P


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.fixture
def fast(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(P, "LOG_INTERVAL_S", 0.02)
    monkeypatch.setattr(P, "TTY_INTERVAL_S", 0.02)


def _run(stream: io.StringIO, steps: int = 6, enabled: bool = True) -> None:
    bar = P.Progress(steps, enabled=enabled, stream=stream)
    for _ in range(steps):
        time.sleep(0.03)
        bar.update(7)
    bar.close()


def test_off_a_tty_whole_lines_with_rate_and_eta(fast: None) -> None:
    out = io.StringIO()
    _run(out)
    text = out.getvalue()
    assert "\r" not in text
    lines = text.splitlines()
    assert len(lines) >= 3
    for line in lines:
        assert line.startswith("build: ") and "scenes/s" in line and "ETA" in line and "samples/s" in line
    assert lines[-1].startswith("build: 6/6 scenes (100%)") and "42 samples" in lines[-1]


def test_on_a_tty_redrawn_frames(fast: None) -> None:
    out = _Tty()
    _run(out)
    text = out.getvalue()
    assert "\r" in text and "6/6" in text and text.endswith("\n")


def test_short_work_and_disabled_print_nothing() -> None:
    out = io.StringIO()
    bar = P.Progress(3, stream=out)  # the real 5 s interval: three quick updates show nothing
    for _ in range(3):
        bar.update(1)
    bar.close()
    assert out.getvalue() == ""
    out = io.StringIO()
    P.LOG_INTERVAL_S, old = 0.0, P.LOG_INTERVAL_S
    try:
        _run(out, enabled=False)
    finally:
        P.LOG_INTERVAL_S = old
    assert out.getvalue() == ""


def test_resumed_build_starts_at_done(fast: None) -> None:
    out = io.StringIO()
    bar = P.Progress(10, stream=out, done=8)
    for _ in range(2):
        time.sleep(0.03)
        bar.update(1)
    bar.close()
    assert out.getvalue().splitlines()[-1].startswith("build: 10/10 scenes")
    assert bar.done == 10 and bar.samples == 2


def test_unknown_total_has_no_eta(fast: None) -> None:
    out = io.StringIO()
    bar = P.progress_bar(None, "eval", "rows", stream=out)
    for _ in range(3):
        time.sleep(0.03)
        bar.update(5)
    bar.close()
    last = out.getvalue().splitlines()[-1]
    assert last.startswith("eval: 15 rows") and "ETA" not in last
