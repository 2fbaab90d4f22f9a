"""Benchmark of the Monte-Carlo study against the serial single-run simulation."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from fsmc_ros.core.config import load_config
from fsmc_ros.core.params import LAWS
from fsmc_ros.studies.study import run_study


def bench_study(runs: int = 1000, serial_runs: int = 5) -> dict[str, Any]:
    """
    Wall time of the default study with ``runs`` runs of 10 s at dt = 1 ms, and its speed-up.

    The serial reference runs the single simulation on the first ``serial_runs`` scenarios of
    every law and extrapolates the mean time per run to ``runs`` runs x laws.
    """
    from fsmc_ros.core.simulation import simulate
    result = run_study(runs=runs, seed=0, duration=10.0, dt=0.001, progress=False)
    base = load_config().with_values(scenario__duration=10.0, scenario__dt=0.001,
                                     scenario__trajectory='sine',
                                     scenario__reference='consistent')
    spec = result.samples.spec
    per_run = []
    for law in LAWS:
        cfg_law = base.with_values(kinematic__law=law)
        t0 = time.perf_counter()
        for i in range(min(serial_runs, runs)):
            simulate(spec.run_config(cfg_law, i))
        per_run.append((time.perf_counter() - t0) / min(serial_runs, runs))
    serial = float(np.mean(per_run)) * runs * len(LAWS)
    return {'study_1000_runs_s': result.wall_s,
            'study_runs': runs, 'study_laws': len(LAWS),
            'study_serial_estimate_s': serial,
            'study_speedup_vs_serial': serial / result.wall_s,
            'study_serial_note': f'serial = mean time of simulate() over {serial_runs} runs '
                                 f'per law, extrapolated to {runs} runs x {len(LAWS)} laws'}
