"""Agent pasts and futures with the exact semantics of nuscenes-devkit 1.2.0's ``PredictHelper``.

``PredictHelper._iterate`` walks an instance's ``prev`` (past) or ``next`` (future) annotation links from
the annotation at the given sample, keeping annotations while the elapsed time
``|t - t0| / 1e6 s < seconds + 0.15`` and at most ``int(2 * seconds)`` of them; the start annotation is
not included; ``seconds == 0`` gives nothing and ``seconds < 0`` is an error. Pasts are returned in
**descending** time (row 0 is the most recent), futures in ascending time. Positions are the global
``translation[:2]`` (``in_agent_frame=False``). Where the devkit returns shape ``(0,)`` for no
annotations, these functions return ``(0, 2)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from goalnet_data.sources.nuscenes.annotations import AnnotationTable

BUFFER_S = 0.15
"""PredictHelper's time buffer, seconds."""

MICROSECONDS_PER_SECOND = 1e6
EXPECTED_SAMPLES_PER_SECOND = 2


def iterate_annotations(
    annotations: AnnotationTable,
    sample_timestamp_us: NDArray[np.int64],
    start: int,
    seconds: float,
    direction: str,
) -> list[int]:
    """Annotation indices reached from ``start`` the way ``PredictHelper._iterate`` reaches them.

    Args:
        annotations: the annotation table.
        sample_timestamp_us: (S,) sample timestamps.
        start: index of the starting annotation.
        seconds: how far to go, seconds, >= 0.
        direction: ``"prev"`` (past, descending time) or ``"next"`` (future, ascending).

    Returns:
        Annotation indices, in walk order.

    Raises:
        ValueError: negative ``seconds`` or a bad ``direction``.
    """
    if direction not in ("prev", "next"):
        raise ValueError(f"direction must be 'prev' or 'next', got {direction!r}")
    if seconds < 0:
        raise ValueError(f"Parameter seconds must be non-negative. Received {seconds}.")
    if seconds == 0:
        return []
    links = annotations.prev if direction == "prev" else annotations.next
    seconds_with_buffer = seconds + BUFFER_S
    starting_time = int(sample_timestamp_us[annotations.sample[start]])
    max_annotations = int(EXPECTED_SAMPLES_PER_SECOND * seconds)
    out: list[int] = []
    current = start
    time_elapsed = 0.0
    while time_elapsed <= seconds_with_buffer and len(out) < max_annotations:
        nxt = int(links[current])
        if nxt < 0:
            break
        current = nxt
        current_time = int(sample_timestamp_us[annotations.sample[current]])
        time_elapsed = abs(current_time - starting_time) / MICROSECONDS_PER_SECOND
        if time_elapsed < seconds_with_buffer:
            out.append(current)
    return out


def xy_of(annotations: AnnotationTable, indices: list[int]) -> NDArray[np.float64]:
    """(n, 2) global positions of the given annotations; (0, 2) for none."""
    return annotations.translation[np.asarray(indices, dtype=np.int64), :2].reshape(-1, 2)
