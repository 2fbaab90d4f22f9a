"""
Compile the kernels now: the background compile and ``compile_aside``'s child run this.

``python -m fsmc_ros.core.precompile [--now] [run_serial] [passes] [run_laws_serial] ...``
compiles (or loads) the named kernels of :data:`fsmc_ros.core.compiled.KERNELS` into the
cache and stamps them ready, the way the commands would on their first call
(doc/first_run.md). ``python -m fsmc_ros.core.precompile --install`` compiles every kernel
into the install cache (:func:`fsmc_ros.core.cache.install_cache_root`), in one process per
core; ``.ci/setup`` runs it, and every user cache then starts from it. Nothing imports this
module.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from fsmc_ros.core import batch, cache, compiled, metrics
from fsmc_ros.core.config import Config, load_config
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
        elif name == 'replay_base':
            _compile_replay(config)
        elif name in compiled.KERNELS:
            # the study's path: every law together (run_laws_*), or one law (run_*)
            laws = LAWS if name.startswith('run_laws') else LAWS[:1]
            spec = batch.spec_from_configs([config, config])[1]
            batch.prepare_metrics(config, spec, laws,
                                  threads=1 if name.endswith('_serial') else 2)
        else:
            raise ValueError(f'unknown kernel {name!r}; known: {", ".join(compiled.KERNELS)}')


def _compile_replay(config: Config) -> None:
    """Compile (or load) the identification replay with the argument types identify gives."""
    from fsmc_ros.core import kernel
    from fsmc_ros.core.base import base_coefficients
    dt = 0.02
    coef = np.array(base_coefficients(config.base, config.plant, dt, ticks=0.0), dtype=float)
    commands = np.zeros(3)
    with compiled.compiling('replay_base'):
        kernel.replay_base(np.empty((5, 3)), commands, commands,
                           kernel.gains(config.robot, kernel.RobotGains),
                           kernel.gains(config.base, kernel.BaseGains), coef, dt, np.zeros(3))


# The kernels of an install, in groups of about equal compile time (one process each).
INSTALL_GROUPS = (('run_laws_serial', 'run_laws_parallel', 'passes'),
                  ('run_serial', 'run_parallel', 'replay_base'))
# [s] an install's compile in one process and in two, on the 2-core development VM (2026-12)
INSTALL_S = {1: 40.0, 2: 21.0}


def install(jobs: int | None = None) -> int:
    """
    Compile every kernel into the install cache, in ``jobs`` processes; return an exit code.

    Each process is this module on a group of :data:`INSTALL_GROUPS`, with the install
    cache as its user cache (``XDG_CACHE_HOME``): the kernels, their stamps and the paper's
    fuzzy surface land below ``<install cache>/``. Already compiled kernels load in a
    fraction of a second, so running it again is cheap.
    """
    root = cache.install_cache_root()
    if root is None:
        print('fsmc: FSMC_INSTALL_CACHE is empty: no install cache to compile into',
              file=sys.stderr)
        return 2
    if not cache.writable_dir(root):
        print(f'fsmc: the install cache {root} is not writable: the kernels will compile '
              'on first use instead', file=sys.stderr)
        return 0
    jobs = max(1, min(jobs or os.cpu_count() or 1, len(INSTALL_GROUPS)))
    groups = ([[n for g in INSTALL_GROUPS for n in g]] if jobs == 1 else
              [list(g) for g in INSTALL_GROUPS])
    env = {k: v for k, v in os.environ.items()
           if k not in ('NUMBA_CACHE_DIR', 'FSMC_INSTALL_CACHE')}
    env.update(XDG_CACHE_HOME=str(root.parent), FSMC_INSTALL_CACHE='',
               FSMC_ENGINE='compiled', FSMC_BACKGROUND_COMPILE='0')
    estimate = INSTALL_S[len(groups)]
    compiled.note(f'compiling every kernel into the install cache {root}, once per install, '
                  f'in {len(groups)} process(es): ~{estimate:.0f} s')
    t0 = time.perf_counter()
    children = [subprocess.Popen([sys.executable, '-m', __spec__.name, '--now', *group],
                                 env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.PIPE, text=True) for group in groups]
    failed = []
    for child, group in zip(children, groups):
        _, err = child.communicate()
        if child.returncode != 0:
            failed.append(f'{" ".join(group)}: {(err.strip().splitlines() or ["?"])[-1]}')
    if failed:
        for line in failed:
            print(f'fsmc: compiling into the install cache failed: {line}', file=sys.stderr)
        return 1
    _prune(root / 'numba')
    compiled.note(f'the kernels are in the install cache ({time.perf_counter() - t0:.0f} s)')
    return 0


def _prune(numba_dir: Path) -> None:
    """Remove the install cache's kernels of other sources (an earlier checkout's)."""
    for old in numba_dir.glob('kernel-*'):
        if old.name != compiled.CACHE_DIR.name and old.is_dir():
            shutil.rmtree(old, ignore_errors=True)


def main(argv: Sequence[str] | None = None) -> int:
    """
    ``python -m fsmc_ros.core.precompile [--now] NAME...``: compile kernels, then exit.

    The background compile's entry point (at nice 10); ``--now``: at the caller's priority
    (:func:`fsmc_ros.core.compiled.compile_aside`, a compile someone waits for).
    """
    names = list(sys.argv[1:] if argv is None else argv)
    if names == ['--install']:
        return install()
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
