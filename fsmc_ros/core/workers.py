"""
Forked worker pools of the parallel loops (identify's structures, calibrate's predictions).

A pool's workers are forks of the calling process and inherit its signal dispositions: a
caller that ignores or handles SIGTERM would keep a worker alive through ``Pool.terminate``,
which then waits for it forever (a fresh-clone suite hung so once). Each worker restores the
default SIGTERM and ignores SIGINT (Ctrl-C reaches the whole process group: the parent
stops the workers), and a pool that ends normally is closed and joined, never terminated.
"""

from __future__ import annotations

import contextlib
import signal
from typing import Any
from collections.abc import Iterator


def worker_defaults() -> None:
    """Initialize a forked worker: the default SIGTERM, SIGINT ignored."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextlib.contextmanager
def fork_pool(processes: int) -> Iterator[Any]:
    """Yield a pool of ``processes`` forked workers; close and join it (terminate on error)."""
    import multiprocessing
    pool = multiprocessing.get_context('fork').Pool(processes, initializer=worker_defaults)
    try:
        yield pool
    except BaseException:
        pool.terminate()
        pool.join()
        raise
    pool.close()
    pool.join()
