"""
Where the independent tasks of a study, a tuning or an analysis run: here, or on Dask.

A job is split into tasks *before* it is given to an executor (a study: one task per law and
chunk of :data:`CHUNK_RUNS` runs; a tuning: one per candidate and chunk; an analysis: one
per bag), and every task carries all it needs (its config, its slice of the drawn samples,
its seeds). The executor only decides where the tasks run and returns their results in task
order, so a result never depends on where, or on how many workers, it ran.

- ``scheduler=None`` (the default): in this process, or in ``jobs`` forked worker processes
  of this machine (no cluster to start).
- ``scheduler='tcp://HOST:PORT'``: on a running Dask cluster (``dask scheduler`` and
  ``dask worker`` processes with this package installed), through ``dask.distributed``.
"""

from __future__ import annotations

import multiprocessing
import re
from typing import Any
from collections.abc import Callable, Sequence

from fsmc_ros.core.params import ConfigError
from fsmc_ros.core.workers import worker_defaults

# Runs of one batch task: fixed, so the chunks (and their results) are the same everywhere.
# Large, because the numpy loop costs per step nearly as much for 50 runs as for 500.
CHUNK_RUNS = 500
SCHEDULER_PATTERN = re.compile(r'^(tcp|tls|inproc|ucx)://[^\s/:]+(:\d{1,5})?$')
CONNECT_TIMEOUT_S = 10.0  # [s] to reach the scheduler before giving up


class ClusterError(ConfigError):
    """A scheduler address that cannot be used, or a cluster that failed a task."""


def check_scheduler(address: str | None) -> str | None:
    """Return ``address`` if it reads as ``tcp://HOST:PORT``; raise ``ClusterError`` if not."""
    if address is None:
        return None
    if not SCHEDULER_PATTERN.match(address):
        raise ClusterError(f'--scheduler {address!r}: expected a Dask scheduler address '
                           'such as tcp://127.0.0.1:8786')
    return address


def chunks(total: int, size: int = CHUNK_RUNS) -> list[slice]:
    """Split ``range(total)`` into consecutive slices of ``size`` (the last may be shorter)."""
    return [slice(i, min(i + size, total)) for i in range(0, total, size)]


Progress = Callable[[float, int], None]

# How far the task running in this process is (0..1), seen by the process that maps the
# tasks: a slot of a shared array in a local worker process, a callback in this process,
# nothing on a Dask worker. Set by the executor; written by report_progress.
_SLOTS: Any = None
_SLOT = -1
_HOOK: Callable[[float], None] | None = None


_HERE = False  # True while this process runs the tasks itself (no worker)


def task_threads() -> int | None:
    """Threads a task may use: every core when run here, one in a worker (one per core)."""
    return None if _HERE else 1


def report_progress(fraction: float) -> None:
    """Say how far (0..1) the current task is, for the progress bar of whoever mapped it."""
    if _HOOK is not None:
        _HOOK(fraction)
    elif _SLOTS is not None and _SLOT >= 0:
        _SLOTS[_SLOT] = fraction


def _init_worker(slots: Any, counter: Any) -> None:
    """Give a local worker process its slot in the shared progress array."""
    global _SLOTS, _SLOT
    # Ctrl-C reaches the whole process group: the parent stops the workers (terminate),
    # whose SIGTERM is the default whatever handler the parent had (core.workers)
    worker_defaults()
    with counter.get_lock():
        _SLOT = counter.value
        counter.value += 1
    _SLOTS = slots


def _run_reporting(func: Callable[[Any], Any], task: Any) -> Any:
    """Run one task in a local worker, its slot at 0 before and after."""
    report_progress(0.0)
    try:
        return func(task)
    finally:
        report_progress(0.0)


class Executor:
    """Run a list of picklable tasks with a module-level function; results in task order."""

    def __init__(self, scheduler: str | None = None, jobs: int | None = None) -> None:
        self.scheduler = check_scheduler(scheduler)
        self.jobs = 1 if jobs is None else max(1, int(jobs))
        self._client: Any = None
        self._pool: Any = None
        self._slots: Any = None

    def connect(self) -> None:
        """Reach the scheduler now (if any), so that a wrong address fails first."""
        if self.scheduler:
            self._dask_client()

    def _dask_client(self) -> Any:
        if self._client is None:
            try:
                from distributed import Client
            except ImportError as exc:
                raise ClusterError(f'--scheduler needs dask.distributed ({exc})') from None
            try:
                self._client = Client(self.scheduler, timeout=CONNECT_TIMEOUT_S,
                                      set_as_default=False)
            except (OSError, TimeoutError) as exc:
                msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                raise ClusterError(f'cannot reach the Dask scheduler {self.scheduler}: '
                                   f'{msg}') from None
        return self._client

    def where(self, tasks: int) -> str:
        """Where :meth:`map` runs ``tasks`` tasks: ``here``, ``workers`` (forked) or ``dask``."""
        if self.scheduler:
            return 'dask'
        if self.jobs == 1 or tasks == 1 or \
                'fork' not in multiprocessing.get_all_start_methods():
            return 'here'
        return 'workers'

    def map(self, func: Callable[[Any], Any], tasks: Sequence[Any],
            progress: Progress | None = None) -> list[Any]:
        """Return ``[func(t) for t in tasks]``, run here, in local processes or on Dask."""
        tasks = list(tasks)
        if not tasks:
            return []
        where = self.where(len(tasks))
        if where == 'dask':
            return self._map_dask(func, tasks, progress)
        if where == 'here':
            return self._map_here(func, tasks, progress)
        return self._map_local(func, tasks, progress)

    @staticmethod
    def _map_here(func: Callable[[Any], Any], tasks: list[Any],
                  progress: Progress | None) -> list[Any]:
        global _HOOK, _HERE
        out: list[Any] = []
        for i, task in enumerate(tasks):
            if progress is not None:
                _HOOK = lambda f, i=i: progress(i + f, len(tasks))  # noqa: E731
            _HERE = True
            try:
                out.append(func(task))
            finally:
                _HOOK, _HERE = None, False
            if progress is not None:
                progress(i + 1, len(tasks))
        return out

    def _map_local(self, func: Callable[[Any], Any], tasks: list[Any],
                   progress: Progress | None) -> list[Any]:
        if self._pool is None:
            # Kept for the executor's life: a tuning maps once per generation, and forked
            # workers keep what they built (the fuzzy control surface) between the maps.
            ctx = multiprocessing.get_context('fork')
            self._slots = ctx.Array('d', self.jobs, lock=False)
            self._pool = ctx.Pool(self.jobs, initializer=_init_worker,
                                  initargs=(self._slots, ctx.Value('i', 0)))
        pending = [self._pool.apply_async(_run_reporting, (func, t)) for t in tasks]
        shown = 0.0  # the slots and the ready flags change apart: never show less than before
        while True:
            done = sum(r.ready() for r in pending)
            if progress is not None:
                partial = sum(self._slots[:]) if done < len(tasks) else 0.0
                shown = max(shown, min(done + partial, len(tasks)))
                progress(shown, len(tasks))
            if done == len(tasks):
                break
            pending[next(i for i, r in enumerate(pending) if not r.ready())].wait(0.25)
        return [r.get() for r in pending]

    def _map_dask(self, func: Callable[[Any], Any], tasks: list[Any],
                  progress: Progress | None) -> list[Any]:
        from distributed import as_completed
        client = self._dask_client()
        # pure=False: a task is never skipped as a duplicate of another of the same inputs.
        futures = client.map(func, tasks, pure=False)
        try:
            with client.as_current():  # as_completed finds the client as the current one
                for done, future in enumerate(as_completed(futures, raise_errors=False), 1):
                    if future.status == 'error':
                        exc = future.exception()
                        if type(exc).__module__.startswith('fsmc_ros'):
                            raise exc  # the package's own (user) errors, as in this process
                        raise ClusterError(f'a task failed on the cluster: '
                                           f'{type(exc).__name__}: {exc}')
                    if progress is not None:
                        progress(done, len(tasks))
            return client.gather(futures)
        finally:
            for f in futures:
                f.release()

    def close(self, abort: bool = False) -> None:
        """Stop the local workers (at once if ``abort``); disconnect from the cluster."""
        if self._pool is not None:
            if abort:
                self._pool.terminate()
            else:
                self._pool.close()
            self._pool.join()
            self._pool = None
        if self._client is not None:
            self._client.close()
            self._client = None

    def __enter__(self) -> Executor:
        """Enter a with block."""
        return self

    def __exit__(self, kind: Any, *exc: Any) -> None:
        """Stop the workers on leaving a with block: at once if it ended by an exception."""
        self.close(abort=kind is not None)
