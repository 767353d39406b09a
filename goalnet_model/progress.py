"""A dependency-free progress line on stderr for training: steps, loss, samples/s."""

from __future__ import annotations

import sys
import time


class ProgressBar:
    """Progress over an (estimated) number of steps; redraws at most every ``interval_s``."""

    def __init__(self, total: int, enabled: bool = True, interval_s: float = 0.5, label: str = "") -> None:
        """Start the clock."""
        self.total = max(total, 1)
        self.enabled = enabled
        self.interval_s = interval_s
        self.label = label
        self.done = 0
        self.samples = 0
        self._start = time.perf_counter()
        self._last = 0.0
        self.text = ""

    def update(self, samples: int, text: str = "") -> None:
        """One more step of ``samples`` rows; ``text`` is shown after the counters."""
        self.done += 1
        self.samples += samples
        self.text = text
        now = time.perf_counter()
        if self.enabled and now - self._last >= self.interval_s:
            self._last = now
            self._draw(now)

    @property
    def samples_per_s(self) -> float:
        """Throughput so far."""
        return self.samples / max(time.perf_counter() - self._start, 1e-9)

    def _draw(self, now: float) -> None:
        width = 24
        filled = min(width, int(width * self.done / self.total))
        bar = "#" * filled + "-" * (width - filled)
        elapsed = now - self._start
        sys.stderr.write(
            f"\r{self.label}[{bar}] {self.done}/~{self.total} steps  {self.samples_per_s:,.0f} samples/s  "
            f"{elapsed:,.1f} s  {self.text}   "
        )
        sys.stderr.flush()

    def close(self) -> None:
        """Final redraw and newline."""
        if self.enabled:
            self._draw(time.perf_counter())
            sys.stderr.write("\n")
            sys.stderr.flush()
