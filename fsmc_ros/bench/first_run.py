"""
The first run of a fresh install against the second, for ``fsmc bench`` (doc/first_run.md).

Each command runs twice in fresh processes on a temporary, empty cache directory
(``XDG_CACHE_HOME``; ``NUMBA_CACHE_DIR`` unset, so numba's cache is below it): the first
run is what a new user waits for, the second is a warm run. ``fsmc sim --json`` on the
cold cache runs interpreted and starts a background compile; the second run is taken once
that compile has finished (the compiled path, warm). ``fsmc study --runs 1000`` has a cache
of its own: its first run compiles the study kernel once, before its workers start.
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


def _env(cache: str) -> dict[str, str]:
    """Return this environment on an empty cache, the loop choice left to the command."""
    env = {k: v for k, v in os.environ.items()
           if k not in ('NUMBA_CACHE_DIR', 'FSMC_ENGINE', 'FSMC_BACKGROUND_COMPILE')}
    env['XDG_CACHE_HOME'] = cache
    return env


def _timed(args: list[str], env: dict[str, str]) -> tuple[float, str]:
    """Wall time of one command in a fresh process [s], and its stderr."""
    t0 = time.perf_counter()
    out = subprocess.run(CLI + args, env=env, stdout=subprocess.DEVNULL,
                         stderr=subprocess.PIPE, text=True, check=True, timeout=1800)
    return time.perf_counter() - t0, out.stderr


def _compile_times(cache: str) -> dict[str, float]:
    try:
        return json.loads((Path(cache) / 'fsmc_ros' / 'numba' / 'compile-times.json')
                          .read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return {}


def _engine(stderr: str) -> str:
    return 'interpreted' if 'this run is interpreted' in stderr else 'compiled'


def bench_first_run(study_runs: int = 1000) -> dict[str, Any]:
    """First and second wall time of ``fsmc sim --json`` and ``fsmc study``, empty caches."""
    figures: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix='fsmc_first_sim_') as cache:
        env = _env(cache)
        sim = ['sim', '--json']
        first, err = _timed(sim, env)
        figures['first_sim_engine'] = _engine(err)
        (kernel_dir,) = (Path(cache) / 'fsmc_ros' / 'numba').glob('kernel-*')
        figures['first_sim_background_wait_s'] = wait_background_compile(kernel_dir)
        warm, err = _timed(sim, env)
        figures.update(first_sim_s=first, warm_sim_s=warm, first_sim_over_warm=first / warm,
                       warm_sim_engine=_engine(err))
        times = _compile_times(cache)
        figures['sim_background_compile_s'] = (times.get('run_serial', 0.0)
                                               + times.get('passes', 0.0))
    with tempfile.TemporaryDirectory(prefix='fsmc_first_study_') as cache:
        env = _env(cache)
        study = ['study', '--runs', str(study_runs), '--json', '--no-progress']
        first, err = _timed(study, env)
        figures['first_study_said_compiling'] = 'compiling the study kernel' in err
        warm, _ = _timed(study, env)
        times = _compile_times(cache)
        figures.update(first_study_s=first, warm_study_s=warm,
                       first_study_over_warm=first / warm,
                       study_compile_s=times.get('run_laws_serial',
                                                 times.get('run_laws_parallel', 0.0)),
                       first_run_load_average=load_average())
    return figures
