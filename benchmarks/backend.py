"""Where the independent jobs of a long run execute: this process, a local process pool (the
default), or Ray, on a local instance or an existing cluster.

A :class:`Backend` names the engine (the ``--backend``, ``--workers`` and ``--address``
options of :func:`benchmarks.cli_args.add_backend_options`); :meth:`Backend.open` gives an
:class:`Executor` that runs a module-level function over jobs, either in job order
(:meth:`Executor.map`) or as they finish (:meth:`Executor.as_completed`, ``(index, result)``
pairs). Jobs are pure functions of their arguments, so every engine gives the same results;
only the wall time differs. At most :attr:`Executor.slots` times :data:`WINDOW` jobs are in
flight at once (a finished job's slot is refilled at once, in job order), so a run of
millions of jobs keeps little in memory and an interrupt stops it soon. With a
:class:`benchmarks.journal.Journal`, finished jobs are read from it instead of run, and each
new result is added to it as it arrives (an interrupted run resumes).

- ``process``: ``workers`` spawned processes (:class:`concurrent.futures.ProcessPoolExecutor`),
  or this process for one worker.
- ``ray``: one Ray task per job (1 CPU each). Without ``address`` a local Ray instance of
  ``workers`` CPUs is started and shut down at :meth:`Executor.close`; with ``address``
  (``auto``, ``HOST:PORT`` of a head node, ``ray://HOST:PORT``) the run joins that cluster
  and uses all its CPUs. A Ray session already open in this process (``ray.init`` by the
  caller) is used as it is and left open. Every node must have this project and its
  dependencies installed (the same version as the driver).
"""

from __future__ import annotations

import contextlib
import copy
import logging
import os
import socket
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from multiprocessing import get_context
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:
    from benchmarks.journal import Journal

__all__ = ["BACKENDS", "WINDOW", "Backend", "BackendError", "Executor", "run_all", "start_ray"]

logger = logging.getLogger(__name__)

#: The engines of ``--backend``; the first is the default.
BACKENDS = ("process", "ray")
#: Jobs in flight per slot (a worker process or a cluster CPU).
WINDOW = 2
#: s, the wait for a TCP connection to a cluster's head node before Ray is asked to join it.
PROBE_TIMEOUT = 5.0
#: The install hint of the ``ray`` extra.
RAY_INSTALL = "pip install -c constraints.txt -e '.[ray]'"

J = TypeVar("J")
R = TypeVar("R")


class BackendError(RuntimeError):
    """The engine cannot be used: an unknown backend, ray not installed, or a cluster that
    cannot be reached or joined."""


@dataclass(frozen=True)
class Backend:
    """An engine: ``kind`` in :data:`BACKENDS`; ``workers`` processes (``process``) or the
    CPUs of a new local Ray instance (``ray`` without ``address``); ``address`` of an existing
    Ray cluster (``ray`` only; None: start a local instance)."""

    kind: str = "process"
    workers: int = 1
    address: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in BACKENDS:
            raise BackendError(f"unknown backend {self.kind!r}; expected one of {BACKENDS}")
        if isinstance(self.workers, bool) or not isinstance(self.workers, int):
            raise BackendError(f"workers must be an integer >= 1, got {self.workers!r}")
        if self.workers < 1:
            raise BackendError(f"workers must be >= 1, got {self.workers}")
        if self.address is not None and self.kind != "ray":
            raise BackendError(f"--address {self.address!r} needs --backend ray")
        if self.address is not None and not self.address.strip():
            raise BackendError("--address is empty; expected 'auto' or HOST:PORT")

    def check(self) -> None:
        """Fail now, before a long run, when the engine cannot be used: ray not installed,
        or a ``HOST:PORT`` address that accepts no connection (:class:`BackendError`)."""
        if self.kind != "ray":
            return
        _import_ray()
        if self.address is not None:
            _probe(self.address)

    def open(self) -> Executor:
        """The executor of this engine (close it, or use it in a ``with`` block)."""
        if self.kind == "ray":
            return _RayExecutor(self)
        if self.workers == 1:
            return _SerialExecutor()
        return _PoolExecutor(self.workers)


class Executor:
    """Runs a picklable module-level function over jobs (see the module docstring)."""

    #: Jobs that run at once (worker processes, or the CPUs of the Ray cluster).
    slots: int = 1

    def map(
        self, fn: Callable[[J], R], jobs: Sequence[J], journal: Journal | None = None
    ) -> Iterator[R]:
        """``fn(job)`` for every job, in job order."""
        for _, r in self._run(fn, jobs, journal, ordered=True):
            yield r

    def as_completed(
        self, fn: Callable[[J], R], jobs: Sequence[J], journal: Journal | None = None
    ) -> Iterator[tuple[int, R]]:
        """``(index, fn(jobs[index]))`` as each job finishes (journalled jobs first)."""
        return self._run(fn, jobs, journal, ordered=False)

    def _run(
        self, fn: Callable[[J], R], jobs: Sequence[J], journal: Journal | None, ordered: bool
    ) -> Iterator[tuple[int, R]]:
        todo: list[int] = []
        done: dict[int, Any] = {}
        for i, job in enumerate(jobs):
            if journal is not None and job in journal:
                done[i] = journal[job]
            else:
                todo.append(i)
        if not ordered:
            yield from done.items()
            done.clear()
        nxt = 0  # ordered: the next index to yield
        for i, r in self._execute(fn, [jobs[i] for i in todo], todo):
            if journal is not None:
                journal.add(jobs[i], r)
            if not ordered:
                yield i, r
                continue
            done[i] = r
            while nxt in done:
                yield nxt, done.pop(nxt)
                nxt += 1
        while nxt in done:  # the journalled tail of an ordered run
            yield nxt, done.pop(nxt)
            nxt += 1

    def _execute(
        self, fn: Callable[[J], R], jobs: Sequence[J], index: Sequence[int]
    ) -> Iterator[tuple[int, R]]:
        """``(index[k], fn(jobs[k]))`` as the jobs finish (:meth:`_run` restores the order)."""
        raise NotImplementedError

    def close(self) -> None:
        """Release the workers (and a Ray instance this executor started)."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class _SerialExecutor(Executor):
    def _execute(self, fn, jobs, index):  # type: ignore[no-untyped-def]
        for i, job in zip(index, jobs, strict=True):
            yield i, fn(job)


def _init_worker(level: int) -> None:
    logging.basicConfig(level=level)


class _PoolExecutor(Executor):
    def __init__(self, workers: int) -> None:
        self.slots = workers
        self._pool: ProcessPoolExecutor | None = None

    def _executor(self) -> ProcessPoolExecutor:
        if self._pool is None:
            os.environ.setdefault("OMP_NUM_THREADS", "1")  # inherited by the workers
            level = logging.getLogger().getEffectiveLevel()
            self._pool = ProcessPoolExecutor(
                self.slots, mp_context=get_context("spawn"), initializer=_init_worker,
                initargs=(level,),
            )  # fmt: skip
        return self._pool

    def _execute(self, fn, jobs, index):  # type: ignore[no-untyped-def]
        if not jobs:
            return
        pool = self._executor()
        work = iter(zip(index, jobs, strict=True))
        pending: deque[tuple[int, Future]] = deque()

        def fill() -> None:
            while len(pending) < WINDOW * self.slots:
                nxt = next(work, None)
                if nxt is None:
                    return
                pending.append((nxt[0], pool.submit(fn, nxt[1])))

        fill()
        while pending:
            finished, _ = wait([f for _, f in pending], return_when=FIRST_COMPLETED)
            for item in [p for p in pending if p[1] in finished]:
                pending.remove(item)
                yield item[0], item[1].result()
            fill()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None


def _import_ray() -> Any:
    try:
        import ray
    except ImportError:
        msg = f"--backend ray needs ray, which is not installed ({RAY_INSTALL})"
        raise BackendError(msg) from None
    return ray


def _probe(address: str) -> None:
    """A TCP connection to ``HOST:PORT`` (or ``ray://HOST:PORT``) within :data:`PROBE_TIMEOUT`
    (Ray itself would wait for an unreachable head node without end); ``auto`` is left to Ray."""
    target = address.removeprefix("ray://")
    if target == "auto":
        return
    host, sep, port = target.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise BackendError(f"--address {address!r}: expected 'auto' or HOST:PORT")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=PROBE_TIMEOUT):
            pass
    except OSError as exc:
        raise BackendError(f"no Ray cluster reachable at --address {address!r}: {exc}") from None


def start_ray(backend: Backend) -> bool:
    """Join the Ray cluster of ``backend.address`` or start a local instance of
    ``backend.workers`` CPUs, unless a Ray session is open in this process already; True
    when this call opened the session (the caller then shuts it down with ``ray.shutdown``).
    Raises :class:`BackendError` (ray missing, a cluster that cannot be reached or joined)."""
    ray = _import_ray()
    if ray.is_initialized():
        return False
    kw: dict[str, Any] = {"include_dashboard": False, "logging_level": logging.WARNING}
    if backend.address is None:
        kw.update(address="local", num_cpus=backend.workers)
    else:
        _probe(backend.address)
        kw.update(address=backend.address)
    try:
        ray.init(**kw)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        where = backend.address or "a new local instance"
        msg = " ".join(str(exc).split())
        raise BackendError(f"cannot start Ray on {where}: {msg}") from None
    return True


class _RayExecutor(Executor):
    def __init__(self, backend: Backend) -> None:
        self._owned = start_ray(backend)
        self._ray = ray = _import_ray()
        self.slots = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._remote: dict[Callable, Any] = {}

    def _task(self, fn: Callable) -> Any:
        if fn not in self._remote:
            self._remote[fn] = self._ray.remote(num_cpus=1, max_retries=0)(fn)
        return self._remote[fn]

    def _execute(self, fn, jobs, index):  # type: ignore[no-untyped-def]
        ray, task = self._ray, self._task(fn)
        work = iter(zip(index, jobs, strict=True))
        pending: dict[Any, int] = {}  # ObjectRef -> index

        def fill() -> None:
            while len(pending) < WINDOW * self.slots:
                nxt = next(work, None)
                if nxt is None:
                    return
                pending[task.remote(nxt[1])] = nxt[0]

        fill()
        try:
            while pending:
                [ref], _ = ray.wait(list(pending), num_returns=1)
                i = pending.pop(ref)
                # a copy: Ray's numpy arrays are read-only views of its object store, which
                # ends with the session; the process pool's results are plain writable arrays
                yield i, copy.deepcopy(ray.get(ref))
                fill()
        finally:
            for ref in pending:
                with contextlib.suppress(Exception):
                    ray.cancel(ref)

    def close(self) -> None:
        if self._owned:
            self._ray.shutdown()
            self._owned = False


def run_all(
    backend: Backend,
    fn: Callable[[J], R],
    jobs: Sequence[J],
    journal: Journal | None = None,
    progress: bool = False,
    desc: str = "episodes",
) -> list[R]:
    """``[fn(job) for job in jobs]`` on ``backend`` (opened and closed here), with a progress
    bar (:func:`benchmarks.progress.progress_bar`) and the ``journal`` of finished jobs."""
    from benchmarks.progress import progress_bar

    out: list[Any] = [None] * len(jobs)
    bar = progress_bar(len(jobs), progress, desc)  # journalled jobs count at once
    try:
        with backend.open() as ex:
            for i, r in ex.as_completed(fn, jobs, journal):
                out[i] = r
                bar.update()
    finally:
        bar.close()
    return out
