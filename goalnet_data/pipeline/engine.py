"""Build engines: where the per-scene work of a build runs.

An engine maps a scene function over scene keys and yields the results **in key order**, whatever order the
work finishes in. The build groups those results into shards sequentially, so the shards are byte-identical for
any engine and any worker count.

- ``local`` (default): this process (one worker) or a ``multiprocessing`` pool.
- ``ray``: one Ray task per scene (per log window) on a Ray cluster: ``address=None`` starts a private local
  Ray instance for the build and stops it afterwards; an address (``auto``, ``ray://host:10001``,
  ``host:6379``) joins a running cluster, whose nodes must have the same goalnet installed. Ray is the optional
  extra ``goalnet[ray]``, imported only when this engine is used.

The scene function is a module-level function ``fn(source, pipeline, key) -> result``; the source and config
travel to the workers once (the pool's initializer, Ray's object store), the results (Arrow IPC bytes and
JSON-ready dicts) come back through the engine's own transport. Nothing is written to disk by an engine.
"""

from __future__ import annotations

import collections
import enum
import multiprocessing
import os
import platform
import re
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from goalnet_data.errors import GoalnetError
from goalnet_data.pipeline.config import PipelineConfig
from goalnet_data.pipeline.source import SceneSource

SceneFn = Callable[[SceneSource, PipelineConfig, str], Any]
"""A module-level function computing one scene's result (it must be importable by name in the workers)."""

MAX_TASKS_PER_CHILD = 50
"""Pool workers are replaced after this many scenes (bounds the memory a long build can leak)."""


class EngineKind(enum.Enum):
    """The build engines (``goalnet-data build --engine``)."""

    LOCAL = "local"
    RAY = "ray"


class EngineError(GoalnetError):
    """The engine cannot run the build: Ray missing, a cluster unreachable, a worker lost."""


class Engine(Protocol):
    """Maps ``fn`` over ``keys``; results in key order."""

    def map_scenes(self, fn: SceneFn, keys: list[str], source: SceneSource, pipeline: PipelineConfig) -> Iterator[Any]:
        """Yield ``fn(source, pipeline, key)`` for each key, in the order of ``keys``."""
        ...


# --- local ------------------------------------------------------------------------------------------------

_WORKER: dict[str, Any] = {}


def _init_worker(fn: SceneFn, source: SceneSource, pipeline: PipelineConfig) -> None:
    _WORKER["fn"], _WORKER["source"], _WORKER["pipeline"] = fn, source, pipeline


def _pool_task(key: str) -> Any:
    return _WORKER["fn"](_WORKER["source"], _WORKER["pipeline"], key)


@dataclass(frozen=True)
class LocalEngine:
    """This process (``workers`` <= 1) or a process pool of ``workers`` (fork on Linux, else spawn)."""

    workers: int = 1

    def map_scenes(self, fn: SceneFn, keys: list[str], source: SceneSource, pipeline: PipelineConfig) -> Iterator[Any]:
        """See :class:`Engine`."""
        if self.workers <= 1:
            for key in keys:
                yield fn(source, pipeline, key)
            return
        ctx = multiprocessing.get_context("fork" if platform.system() == "Linux" else "spawn")
        init = (fn, source, pipeline)
        with ctx.Pool(self.workers, _init_worker, init, maxtasksperchild=MAX_TASKS_PER_CHILD) as pool:
            yield from pool.imap(_pool_task, keys, chunksize=1)


# --- ray --------------------------------------------------------------------------------------------------


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise EngineError(
            f"--engine ray needs Ray, which is not installed ({exc}); install it with: pip install 'goalnet[ray]'"
        ) from None
    return ray


_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def _one_line(text: str) -> str:
    """The last non-empty line of a (Ray, possibly coloured) message, without terminal colour codes."""
    lines = [ln.strip() for ln in _ANSI.sub("", text).splitlines() if ln.strip()]
    return lines[-1] if lines else "(no message)"


def _code_root() -> str:
    """The directory this goalnet_data package is imported from (for a private local Ray's workers)."""
    return str(Path(__file__).resolve().parents[2])


@dataclass(frozen=True)
class RayEngine:
    """One Ray task per scene.

    Attributes:
        address: Ray cluster address; None starts a private local instance for this build (and stops it).
        num_cpus: CPUs of the private local instance (None: all); ignored when joining a cluster.
        max_in_flight: tasks submitted ahead of the one whose result is consumed next (None: twice the
            cluster's CPUs). Bounds the finished results held in memory while an earlier scene still runs.
    """

    address: str | None = None
    num_cpus: int | None = None
    max_in_flight: int | None = None

    def map_scenes(self, fn: SceneFn, keys: list[str], source: SceneSource, pipeline: PipelineConfig) -> Iterator[Any]:
        """See :class:`Engine`."""
        ray = _import_ray()
        if not keys:  # e.g. a resumed build with every scene done: no cluster needed
            return
        started = False
        if not ray.is_initialized():
            self._connect(ray)
            started = True
        try:
            yield from self._run(ray, fn, keys, source, pipeline)
        finally:
            if started:
                ray.shutdown()

    def _connect(self, ray: Any) -> None:
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if self.address is None:
            # A private instance runs this very code: put its package directory first on the workers' path.
            path = os.pathsep.join(p for p in (_code_root(), os.environ.get("PYTHONPATH", "")) if p)
            kwargs["runtime_env"] = {"env_vars": {"PYTHONPATH": path}}
            if self.num_cpus is not None:
                kwargs["num_cpus"] = self.num_cpus
        else:
            kwargs["address"] = self.address
        try:
            ray.init(**kwargs)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            where = self.address or "a local instance"
            raise EngineError(f"ray: cannot start or join {where}: {str(exc).splitlines()[0]}") from None

    def _run(
        self, ray: Any, fn: SceneFn, keys: list[str], source: SceneSource, pipeline: PipelineConfig
    ) -> Iterator[Any]:
        window = self.max_in_flight or max(2, 2 * int(ray.cluster_resources().get("CPU", 1)))
        task = ray.remote(num_cpus=1, max_retries=2)(fn)
        source_ref, pipeline_ref = ray.put(source), ray.put(pipeline)  # shipped once, not once per task
        pending: collections.deque[tuple[str, Any]] = collections.deque()
        todo = iter(keys)
        try:
            for key in todo:
                pending.append((key, task.remote(source_ref, pipeline_ref, key)))
                if len(pending) >= window:
                    break
            while pending:
                key, ref = pending.popleft()
                yield self._get(ray, key, ref)
                nxt = next(todo, None)
                if nxt is not None:
                    pending.append((nxt, task.remote(source_ref, pipeline_ref, nxt)))
        finally:
            for _, ref in pending:  # an abandoned build (error, strict stop) leaves no work behind
                ray.cancel(ref, force=True)

    @staticmethod
    def _get(ray: Any, key: str, ref: Any) -> Any:
        try:
            return ray.get(ref)
        except ray.exceptions.RayTaskError as exc:
            cause = getattr(exc, "cause", None)
            if isinstance(cause, GoalnetError | ValueError):
                raise cause from None  # the same error the local engine would raise
            what = f"{type(cause).__name__}: {_one_line(str(cause))}" if cause is not None else _one_line(str(exc))
            raise EngineError(f"ray: scene {key}: task failed: {what}") from None
        except ray.exceptions.RayError as exc:  # a lost worker or node, after Ray's own retries
            raise EngineError(f"ray: scene {key}: {type(exc).__name__}: {_one_line(str(exc))}") from None


def make_engine(
    kind: EngineKind | str = EngineKind.LOCAL, workers: int = 1, ray_address: str | None = None
) -> LocalEngine | RayEngine:
    """The engine for ``goalnet-data build --engine KIND``.

    Args:
        kind: ``local`` or ``ray``.
        workers: local: worker processes; ray: CPUs of a private local instance (ignored with ``ray_address``).
        ray_address: Ray cluster to join (ray only).

    Raises:
        ValueError: an unknown engine, ``workers`` < 1, or an address for the local engine.
    """
    try:
        kind = EngineKind(kind)
    except ValueError:
        raise ValueError(f"engine must be one of {[k.value for k in EngineKind]}, got {kind!r}") from None
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if kind is EngineKind.LOCAL:
        if ray_address is not None:
            raise ValueError("--ray-address needs --engine ray")
        return LocalEngine(workers)
    return RayEngine(address=ray_address, num_cpus=None if ray_address else workers)
