"""The fuzz harness itself can fail: untyped exceptions, multi-line messages, lost neighbours and hangs are caught."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from source_harness import Worker, _classify, _untyped


def test_classify_sees_a_lost_neighbour_and_a_multiline_reason() -> None:
    ref = {"good": ("rows", "a"), "victim": ("rows", "b")}
    assert _classify(dict(ref), ref, {"good"})["outcome"] == "identical"
    assert _classify({"good": ("rows", "x"), "victim": ("rows", "b")}, ref, {"good"})["outcome"] == "neighbour_lost"
    assert _classify({"good": ("rows", "a"), "victim": ("skipped", "E: a")}, ref, {"good"})["outcome"] == "skipped"
    assert _classify({"good": ("rows", "a"), "victim": ("skipped", "E: a\nb")}, ref, {"good"})["outcome"] == "multiline"
    assert _classify({"good": ("rows", "a"), "victim": ("rows", "c")}, ref, {"good"})["outcome"] == "changed"


def test_untyped_exceptions_are_findings() -> None:
    try:
        {}["missing"]
    except KeyError as exc:
        assert _untyped(exc)["outcome"] == "traceback"
    assert _untyped(MemoryError())["outcome"] == "memory"


def test_a_worker_that_stops_answering_is_a_failure_not_a_pass() -> None:
    w = Worker("nuscenes")
    w.start()
    try:
        assert w.proc is not None and w.proc.stdin is not None
        w.proc.stdin.close()  # the worker reads end-of-input and exits: the next case gets no answer
        w.proc.stdin = open("/dev/null", "wb")
        out = w.run(0, 0, timeout=5.0)
        assert out["outcome"] in ("hang", "memory")
    finally:
        w.stop()


def test_replays_of_cases_the_long_runs_found(tmp_path: Path) -> None:
    import random

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "sources" / "mcap"))
    from source_harness import ALLOWED, McapCases

    cases = McapCases(tmp_path)
    # mcap seed 7 case 4610: a flipped byte in the FileDescriptorSet made SceneUpdate.metadata a singular field
    out = cases.run(random.Random("mcap:7:4610"))
    assert out["outcome"] in ALLOWED, out
