"""Training and evaluation progress on stderr, through :func:`goalnet_data.pipeline.progress.progress_bar` (tqdm).

:class:`ProgressBar` counts training steps with loss and samples/s; :class:`ProgressStream` is a
:class:`~goalnet_model.loader.ShardStream` that counts the rows it yields (``goalnet-eval``), with the manifest's
eligible-row count of its selection as the total.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import IO, Any

from goalnet_data.pipeline.progress import advance, progress_bar
from goalnet_model.batch import Batch
from goalnet_model.loader import Selection, ShardStream


class ProgressBar:
    """Progress over an (estimated) number of steps: rate, ETA, samples/s and a free ``text`` (the loss).

    Args:
        total: expected steps.
        enabled: show anything.
        interval_s: ignored (kept for callers); redraw intervals are those of ``progress_bar``.
        label: shown first, e.g. ``"epoch 2/10 "``.
        stream: where to write (default stderr).
    """

    def __init__(
        self, total: int, enabled: bool = True, interval_s: float = 0.5, label: str = "", stream: IO[str] | None = None
    ) -> None:
        """Start the clock."""
        self.total = max(total, 1)
        self.enabled = enabled
        self.label = label
        self.done = 0
        self.samples = 0
        self.text = ""
        self._start = time.perf_counter()
        self._bar = progress_bar(self.total, label.strip() or "train", "steps", enabled=enabled, stream=stream)

    def update(self, samples: int, text: str = "") -> None:
        """One more step of ``samples`` rows; ``text`` is shown after the counters."""
        self.done += 1
        self.samples += samples
        self.text = text
        extra = f"{self.samples_per_s:,.0f} samples/s" + (f", {text}" if text else "")
        self._bar.set_postfix_str(extra, refresh=False)
        advance(self._bar)

    @property
    def samples_per_s(self) -> float:
        """Throughput so far."""
        return self.samples / max(time.perf_counter() - self._start, 1e-9)

    def close(self) -> None:
        """Final line."""
        self._bar.close()


_ELIGIBLE = {Selection.TRAIN: "train_eligible_samples", Selection.EVAL: "eval_eligible_samples"}


class ProgressStream(ShardStream):
    """A :class:`ShardStream` that shows the rows it has yielded (same arguments, plus the two below).

    Args:
        *args: as :class:`ShardStream`.
        progress: show the bar.
        desc: what it is for (``eval``).
        **kwargs: as :class:`ShardStream`.
    """

    def __init__(self, *args: Any, progress: bool = True, desc: str = "eval", **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.progress = progress
        self.desc = desc

    def expected_rows(self) -> int | None:
        """The manifest's count of rows this selection keeps (None with a scene filter or no statistic)."""
        if self.scene_filter.scenes:
            return None
        if self.selection is Selection.ALL:
            return self.dataset.manifest.rows
        value = self.dataset.manifest.raw.get("statistics", {}).get(_ELIGIBLE[self.selection])
        return int(value) if isinstance(value, int | float) else None

    def __iter__(self) -> Iterator[Batch]:
        bar = progress_bar(self.expected_rows(), self.desc, "rows", enabled=self.progress)
        try:
            for batch in super().__iter__():
                advance(bar, len(batch))
                yield batch
        finally:
            bar.close()
