"""
Benchmarks of the compiled closed loop (:mod:`fsmc_ros.core.kernel`), for ``fsmc bench``.

- :func:`bench_kernel_sim`: 10 s at 1 ms, warm: the compiled run, the interpreted run of
  the same source, and a loop of the libm calls one step makes (the floor with exact glibc
  maths), all in this process;
- :func:`bench_cold_process`: a fresh ``fsmc sim --json`` process on a warm cache, end to
  end, beside a fresh ``python -c 'import numpy'`` (the floor of any process of the
  package);
- :func:`bench_kernel_compile`: the first run on an empty compile cache, in a subprocess.

The machine's 1-minute load average is reported beside the figures: they are indicative
on a shared machine.
"""

from __future__ import annotations

import functools
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from fsmc_ros.core import compiled

STEPS = 10_001  # 10 s at 1 ms


def load_average() -> float:
    """Return the 1-minute load average (nan where unknown)."""
    try:
        return os.getloadavg()[0]
    except OSError:
        return float('nan')


def _best(fn: Any, repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _libm_floor() -> Any:
    """Return a compiled loop of the libm calls of one paper step (the C-like floor)."""
    import numba

    @numba.njit(nogil=True, error_model='numpy')
    def floor(n: int, a: float) -> float:  # pragma: no cover - compiled
        # error posture: cos, sin, the wrap; the GFTSM power; RK4: 4 x (cos, sin)
        acc = 0.0
        th = a
        for k in range(n):
            c, s = math.cos(th), math.sin(th)
            e = (math.pi - th) % (2.0 * math.pi)  # the wrap of eq. (8)
            acc += c * s + abs(e) ** 0.9
            for _ in range(4):
                acc += math.cos(th + 1e-3 * acc) + math.sin(th - 1e-3 * acc)
            th = th + 1e-9 * acc
        return acc
    return floor


FLOOR_REPEATS = 5


@functools.lru_cache(maxsize=None)
def libm_floor_s() -> float:
    """
    Return the best of :data:`FLOOR_REPEATS` wall times of :data:`STEPS` floor steps [s].

    Measured once per process (no argument: one cache entry), so that every ratio of one
    ``fsmc bench`` run divides by the same floor (``sim`` and ``study``).
    """
    floor = _libm_floor()
    floor(10, 0.3)
    return _best(lambda: floor(STEPS, 0.3), FLOOR_REPEATS)


def bench_kernel_sim(repeats: int = 5) -> dict[str, Any]:
    """Wall time of 10 s of the paper's loop at 1 ms: compiled, interpreted, the libm floor."""
    from fsmc_ros.core.config import load_config
    from fsmc_ros.core.simulation import simulate, simulate_interpreted
    config = load_config(None, {'scenario.duration': 10.0, 'scenario.dt': 0.001})
    simulate(config, engine='compiled')  # compile or load the kernel, build or load the surface
    compiled = _best(lambda: simulate(config, engine='compiled'), repeats)
    interpreted = _best(lambda: simulate_interpreted(config), 1)
    floor_s = libm_floor_s()
    return {'sim_10s_wall_s': compiled, 'sim_realtime_factor': 10.0 / compiled,
            'sim_step_ns': compiled / STEPS * 1e9,
            'sim_interpreted_10s_wall_s': interpreted,
            'sim_speedup_vs_interpreted': interpreted / compiled,
            'libm_floor_step_ns': floor_s / STEPS * 1e9,
            'sim_step_over_libm_floor': compiled / floor_s,
            'sim_load_average': load_average()}


def wait_background_compile(kernel_dir: Path, timeout: float = 900.0) -> float:
    """Wait until no background compile holds ``kernel_dir``; return the seconds waited."""
    t0 = time.perf_counter()
    lock = kernel_dir / compiled.LOCK
    while time.perf_counter() - t0 < timeout:
        try:
            pid = int(lock.read_text(encoding='utf-8').split()[0])
            os.kill(pid, 0)
        except (OSError, ValueError, IndexError):
            break  # no lock, or its process is gone
        time.sleep(0.2)
    return time.perf_counter() - t0


def _fresh(args: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                   check=True, timeout=600)
    return time.perf_counter() - t0


def bench_cold_process(repeats: int = 3) -> dict[str, Any]:
    """End-to-end wall time of a fresh ``fsmc sim --json`` on a warm cache (best of 3)."""
    env = dict(os.environ)
    sim = [sys.executable, '-m', 'fsmc_ros.cli', 'sim', '--json']
    _fresh(sim, env)  # warm the caches (on a cold one: interpreted, and a background compile)
    wait_background_compile(compiled.CACHE_DIR)
    cold = min(_fresh(sim, env) for _ in range(repeats))
    numpy_only = min(_fresh([sys.executable, '-c', 'import numpy'], env)
                     for _ in range(repeats))
    numba_only = min(_fresh([sys.executable, '-c', 'import numba'], env)
                     for _ in range(repeats))
    return {'sim_cold_process_s': cold, 'python_numpy_process_s': numpy_only,
            'python_numba_import_process_s': numba_only,
            'cold_load_average': load_average()}


_COMPILE = '''
import time
t0 = time.perf_counter()
from fsmc_ros.core.batch import simulate_batch
from fsmc_ros.core.config import load_config
from fsmc_ros.core.simulation import simulate
config = load_config(None, {'scenario.duration': 0.1})
t1 = time.perf_counter()
simulate(config, engine='compiled')
t2 = time.perf_counter()
simulate_batch([config, config.with_values(plant__mass_scale=1.5)], threads=2)
t3 = time.perf_counter()
print(t2 - t1, t3 - t2, t1 - t0)
'''


def bench_kernel_compile() -> dict[str, Any]:
    """First run on an empty compile cache (a subprocess with a temporary NUMBA_CACHE_DIR)."""
    with tempfile.TemporaryDirectory(prefix='fsmc_numba_') as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=tmp, FSMC_INSTALL_CACHE='')  # compile here
        out = subprocess.run([sys.executable, '-c', _COMPILE], env=env, capture_output=True,
                             text=True, check=True, timeout=1200)
        single, batch, imports = (float(v) for v in out.stdout.split())
        # the same process on the cache it has just written
        warm = subprocess.run([sys.executable, '-c', _COMPILE], env=env, capture_output=True,
                              text=True, check=True, timeout=600)
        w_single, w_batch, _ = (float(v) for v in warm.stdout.split())
    return {'kernel_compile_s': single, 'kernel_compile_parallel_s': batch,
            'kernel_cache_load_s': w_single, 'kernel_cache_load_parallel_s': w_batch,
            'kernel_import_s': imports, 'compile_load_average': load_average()}


BENCHMARKS = {
    'kernel_sim': bench_kernel_sim,
    'kernel_cold': bench_cold_process,
    'kernel_compile': bench_kernel_compile,
}
