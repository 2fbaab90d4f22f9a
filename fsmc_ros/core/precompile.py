"""
Compile the kernels now: the background compile and ``compile_aside``'s child run this.

``python -m fsmc_ros.core.precompile [--now] [run_serial] [passes] [run_laws_serial] ...``
compiles (or loads) the named kernels of :data:`fsmc_ros.core.compiled.KERNELS` into the
cache and stamps them ready, the way the commands would on their first call
(doc/first_run.md). Nothing imports this module.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Sequence

from fsmc_ros.core import batch, compiled, metrics
from fsmc_ros.core.config import load_config
from fsmc_ros.core.params import LAWS
from fsmc_ros.core.simulation import simulate


def compile_kernels(names: Sequence[str]) -> None:
    """Compile (or load) kernels ``names`` in this process, stamping them ready in the cache."""
    config = load_config(None, {'scenario.duration': 0.01})
    for name in names:
        if name == 'run_serial':
            simulate(config, engine='compiled')
        elif name == 'passes':
            metrics.compiled_passes()
        elif name in compiled.KERNELS:
            # the study's path: every law together (run_laws_*), or one law (run_*)
            laws = LAWS if name.startswith('run_laws') else LAWS[:1]
            spec = batch.spec_from_configs([config, config])[1]
            batch.prepare_metrics(config, spec, laws,
                                  threads=1 if name.endswith('_serial') else 2)
        else:
            raise ValueError(f'unknown kernel {name!r}; known: {", ".join(compiled.KERNELS)}')


def main(argv: Sequence[str] | None = None) -> int:
    """
    ``python -m fsmc_ros.core.precompile [--now] NAME...``: compile kernels, then exit.

    The background compile's entry point (at nice 10); ``--now``: at the caller's priority
    (:func:`fsmc_ros.core.compiled.compile_aside`, a compile someone waits for).
    """
    names = list(sys.argv[1:] if argv is None else argv)
    now = '--now' in names
    names = [n for n in names if n != '--now'] or ['run_serial', 'passes']
    if not now:
        with contextlib.suppress(OSError):
            os.nice(10)
    try:
        print(f'{time.strftime("%Y-%m-%d %H:%M:%S")} pid {os.getpid()}: compiling '
              f'{" ".join(names)} into {compiled.CACHE_DIR}', file=sys.stderr, flush=True)
        compile_kernels(names)
        print(f'{time.strftime("%Y-%m-%d %H:%M:%S")} pid {os.getpid()}: done',
              file=sys.stderr, flush=True)
    finally:
        lock = compiled.CACHE_DIR / compiled.LOCK
        try:
            if lock.read_text(encoding='utf-8').split()[0] == str(os.getpid()):
                lock.unlink()  # the lock of the background compile is this process's
        except (OSError, IndexError):
            pass
    return 0


if __name__ == '__main__':
    sys.exit(main())
