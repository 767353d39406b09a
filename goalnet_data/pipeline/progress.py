"""Progress of long work on stderr, from tqdm: rate and ETA; a live bar on a TTY, a plain line every few seconds off it.

:func:`progress_bar` is the one constructor every command uses (build, synth, train, eval, export, report), so
they look alike and follow the same rule: on a terminal a redrawn bar (every 0.5 s); anywhere else (a log file,
CI, a pipe) one complete line every ``LOG_INTERVAL_S`` and a last one at the end, never carriage-return frames.
Work shorter than the first interval prints nothing.
:class:`Progress` is the build's scene counter on top of it.
"""

from __future__ import annotations

import sys
from typing import IO, Any

LOG_INTERVAL_S = 5.0
"""Off a TTY: seconds between progress lines."""

TTY_INTERVAL_S = 0.5
"""On a TTY: seconds between redraws."""

_LINE_FORMAT = (
    "{desc}: {n_fmt}/{total_fmt}{unit} ({percentage:3.0f}%), {rate_fmt}, elapsed {elapsed}, ETA {remaining}{postfix}"
)
_LINE_FORMAT_NO_TOTAL = "{desc}: {n_fmt}{unit}, {rate_fmt}, elapsed {elapsed}{postfix}"


class _LineWriter:
    """A file for tqdm that turns its carriage-return frames into whole lines on the underlying stream."""

    def __init__(self, stream: IO[str]) -> None:
        self.stream = stream
        self._last = ""

    def write(self, text: str) -> int:
        line = text.replace("\r", "").strip()
        if line and line != self._last:
            self._last = line
            self.stream.write(line + "\n")
        return len(text)

    def flush(self) -> None:
        self.stream.flush()


def progress_bar(
    total: int | None,
    desc: str,
    unit: str,
    enabled: bool = True,
    initial: int = 0,
    stream: IO[str] | None = None,
) -> Any:
    """A ``tqdm.tqdm`` bar on ``stream`` (stderr): live on a TTY, one line every ``LOG_INTERVAL_S`` elsewhere.

    Args:
        total: expected count (None: unknown; then no percentage or ETA).
        desc: what is counted, shown first (``build``, ``epoch 2/10``).
        unit: the unit counted (``scenes``, ``steps``, ``rows``).
        enabled: False gives a silent bar (every method still works).
        initial: already done (a resumed build).
        stream: where to write (default: ``sys.stderr`` at call time).
    """
    from tqdm import tqdm  # here, not at import: the command line starts without it (about 0.1 s)

    out = sys.stderr if stream is None else stream
    tty = bool(getattr(out, "isatty", lambda: False)())
    common: dict[str, Any] = {
        "total": total,
        "desc": desc,
        "unit": f" {unit}",
        "initial": initial,
        "disable": not enabled,
        "leave": True,
        "dynamic_ncols": tty,
        "smoothing": 0.1,
    }
    if tty:
        return tqdm(file=out, mininterval=TTY_INTERVAL_S, delay=TTY_INTERVAL_S, **common)
    fmt = _LINE_FORMAT if total else _LINE_FORMAT_NO_TOTAL
    return tqdm(
        file=_LineWriter(out),
        mininterval=LOG_INTERVAL_S,
        maxinterval=LOG_INTERVAL_S,
        miniters=1,
        delay=LOG_INTERVAL_S,
        bar_format=fmt,
        ascii=True,
        **common,
    )


def advance(bar: Any, n: int = 1) -> None:
    """``bar.update(n)``, raising an estimated total that was too low (tqdm would show ``?`` and 0 %)."""
    if bar.total is not None and bar.n + n > bar.total:
        bar.total = bar.n + n
    bar.update(n)


class Progress:
    """Scenes done / total of a build, with rows and rows/s, through :func:`progress_bar`.

    Args:
        total: scenes to do in all.
        enabled: show anything.
        done: scenes already done (kept from an unfinished build).
        interval_s: ignored (kept for callers); the intervals are :func:`progress_bar`'s.
        stream: where to write (default stderr).
    """

    def __init__(
        self,
        total: int,
        enabled: bool = True,
        done: int = 0,
        interval_s: float | None = None,
        stream: IO[str] | None = None,
    ) -> None:
        """Start the clock."""
        self.total = total
        self.done = done
        self.samples = 0
        self.enabled = enabled and total > 0
        self._bar = (
            progress_bar(total, "build", "scenes", enabled=True, initial=done, stream=stream) if self.enabled else None
        )

    def update(self, samples: int) -> None:
        """One more scene with ``samples`` rows."""
        self.done += 1
        self.samples += samples
        if self._bar is None:
            return
        elapsed = max(self._bar.format_dict.get("elapsed", 0.0), 1e-9)
        self._bar.set_postfix_str(f"{self.samples:,} samples, {self.samples / elapsed:,.0f} samples/s", refresh=False)
        advance(self._bar)

    def close(self) -> None:
        """Final line."""
        if self._bar is not None:
            self._bar.close()
