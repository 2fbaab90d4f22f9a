"""
The first run of a fresh install against the second, for ``fsmc bench`` (doc/first_run.md).

Each command runs twice in fresh processes on a temporary, empty user cache
(``XDG_CACHE_HOME``; ``NUMBA_CACHE_DIR`` unset, so numba's cache is below it): the first
run is what a new user waits for, the second is a warm run. Twice over: with the kernels
compiled at install (``python -m fsmc_ros.core.precompile --install``, what ``.ci/setup``
does, into a temporary install cache timed as ``install_compile_s``), and without an
install cache (``*_no_install_cache_*``): then ``fsmc sim --json`` runs interpreted and
starts a background compile, its second run taken once that compile has finished, and the
first ``fsmc study --runs 1000`` compiles the study kernel once, before its workers start.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from fsmc_ros.bench.kernel import load_average, wait_background_compile

CLI = [sys.executable, '-m', 'fsmc_ros.cli']


def _env(cache: str, install: str) -> dict[str, str]:
    """Return this environment on an empty user cache and install cache ``install``."""
    env = {k: v for k, v in os.environ.items()
           if k not in ('NUMBA_CACHE_DIR', 'FSMC_ENGINE', 'FSMC_BACKGROUND_COMPILE')}
    env.update(XDG_CACHE_HOME=cache, FSMC_INSTALL_CACHE=install)
    return env


def _timed(args: list[str], env: dict[str, str],
           module: str = 'fsmc_ros.cli') -> tuple[float, str]:
    """Wall time of one command in a fresh process [s], and its stderr."""
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, '-m', module, *args], env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         check=True, timeout=1800)
    return time.perf_counter() - t0, out.stderr


def _compile_times(cache: str) -> dict[str, float]:
    try:
        return json.loads((Path(cache) / 'fsmc_ros' / 'numba' / 'compile-times.json')
                          .read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return {}


def _said_interpreted(stderr: str) -> bool:
    """
    Return whether a run said on stderr that it ran interpreted on a cold cache.

    A short ``fsmc sim`` on a warm cache may run interpreted too, silently, when that
    finishes first (doc/first_run.md).
    """
    return 'this run is interpreted' in stderr


def _first_and_warm(install: str, suffix: str, study_runs: int) -> dict[str, Any]:
    """Return the first and second runs of sim and study on empty user caches (``*suffix``)."""
    figures: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix='fsmc_first_sim_') as cache:
        env = _env(cache, install)
        sim = ['sim', '--json']
        first, err = _timed(sim, env)
        figures[f'first_sim{suffix}_said_interpreted'] = _said_interpreted(err)
        (kernel_dir,) = (Path(cache) / 'fsmc_ros' / 'numba').glob('kernel-*')
        figures[f'first_sim{suffix}_background_wait_s'] = wait_background_compile(kernel_dir)
        warm, err = _timed(sim, env)
        figures.update({f'first_sim{suffix}_s': first, f'warm_sim{suffix}_s': warm,
                        f'first_sim{suffix}_over_warm': first / warm,
                        f'warm_sim{suffix}_said_interpreted': _said_interpreted(err)})
        times = _compile_times(cache)
        figures[f'sim{suffix}_background_compile_s'] = (times.get('run_serial', 0.0)
                                                        + times.get('passes', 0.0))
    with tempfile.TemporaryDirectory(prefix='fsmc_first_study_') as cache:
        env = _env(cache, install)
        study = ['study', '--runs', str(study_runs), '--json', '--no-progress']
        first, err = _timed(study, env)
        figures[f'first_study{suffix}_said_compiling'] = 'compiling the study kernel' in err
        warm, _ = _timed(study, env)
        times = _compile_times(cache)
        figures.update({f'first_study{suffix}_s': first, f'warm_study{suffix}_s': warm,
                        f'first_study{suffix}_over_warm': first / warm,
                        f'study{suffix}_compile_s': times.get(
                            'run_laws_serial', times.get('run_laws_parallel', 0.0))})
    return figures


def bench_first_run(study_runs: int = 1000) -> dict[str, Any]:
    """
    First and second wall time of ``fsmc sim --json`` and ``fsmc study``, empty user caches.

    As installed by ``.ci/setup`` (the kernels compiled into an install cache first,
    ``install_compile_s``: here a temporary one) and, ``*_no_install_cache_*``, as a
    package installed without it (each command compiles what it runs, or runs interpreted).
    """
    with tempfile.TemporaryDirectory(prefix='fsmc_install_') as install:
        env = _env(install, install)
        compile_s, _ = _timed(['--install'], env, module='fsmc_ros.core.precompile')
        figures: dict[str, Any] = {'install_compile_s': compile_s}
        figures.update(_first_and_warm(install, '', study_runs))
    figures.update(_first_and_warm('', '_no_install_cache', study_runs))
    figures['first_run_load_average'] = load_average()
    return figures
