"""A dependency-free progress line on stderr: scenes done / total, samples/s, elapsed."""

from __future__ import annotations

import sys
import time


class Progress:
    """Progress over a known number of scenes; prints at most every ``interval_s``."""

    def __init__(self, total: int, enabled: bool = True, done: int = 0, interval_s: float = 0.5) -> None:
        """Start the clock."""
        self.total = total
        self.done = done
        self.samples = 0
        self.enabled = enabled and total > 0
        self.interval_s = interval_s
        self._start = time.perf_counter()
        self._last = 0.0
        self._printed = -1

    def update(self, samples: int) -> None:
        """One more scene with ``samples`` rows."""
        self.done += 1
        self.samples += samples
        now = time.perf_counter()
        if self.enabled and (now - self._last >= self.interval_s or self.done == self.total):
            self._last = now
            self._print(now)

    def _print(self, now: float) -> None:
        self._printed = self.done
        elapsed = max(now - self._start, 1e-9)
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        bar = "#" * filled + "-" * (width - filled)
        sys.stderr.write(
            f"\r[{bar}] {self.done}/{self.total} scenes  {self.samples} samples  "
            f"{self.samples / elapsed:,.0f} samples/s  {elapsed:,.1f} s"
        )
        sys.stderr.flush()

    def close(self) -> None:
        """End the line."""
        if self.enabled:
            if self._printed != self.done:
                self._print(time.perf_counter())
            sys.stderr.write("\n")
            sys.stderr.flush()
