"""Benchmark of the Monte-Carlo study against the serial single-run simulation."""

from __future__ import annotations

import os
import time
from typing import Any

import numpy as np

from fsmc_ros.bench.kernel import libm_floor_s, STEPS
from fsmc_ros.core.config import load_config
from fsmc_ros.core.params import LAWS
from fsmc_ros.studies.study import run_study


def _breakdown(base: Any, spec: Any, runs: int = 128) -> dict[str, float]:
    """
    Where a study run's time goes, on one thread: its simulation, its metrics, an FFT.

    The study's own code path (:func:`fsmc_ros.core.batch.batch_metrics`, every law) on its
    first ``runs`` runs; the FFT is of one mean-removed series of a run's length (the
    metrics take four per run and law).
    """
    from fsmc_ros.core.batch import batch_metrics
    batch_metrics(base, spec.subset(0, 2), LAWS, threads=1)   # load the compiled code first
    part = spec.subset(0, min(runs, spec.size))
    timings: dict[str, float] = {}
    batch_metrics(base, part, LAWS, threads=1, timings=timings)
    count = part.size * len(LAWS)
    d = np.random.default_rng(0).standard_normal(int(round(base.scenario.duration
                                                           / base.scenario.dt)) + 1)
    d -= np.mean(d)
    repeats = 50
    t0 = time.perf_counter()
    for _ in range(repeats):
        np.fft.rfft(d)
    return {'study_sim_ms_per_run': timings['simulate_s'] / count * 1e3,
            'study_metrics_ms_per_run': timings['metrics_s'] / count * 1e3,
            'study_fft_ms_per_series': (time.perf_counter() - t0) / repeats * 1e3,
            'study_samples_per_series': int(len(d))}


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
    simulate(spec.run_config(base, 0), engine='compiled')   # load the compiled single run first
    per_run = []
    for law in LAWS:
        cfg_law = base.with_values(kinematic__law=law)
        t0 = time.perf_counter()
        for i in range(min(serial_runs, runs)):
            simulate(spec.run_config(cfg_law, i), engine='compiled')
        per_run.append((time.perf_counter() - t0) / min(serial_runs, runs))
    serial = float(np.mean(per_run)) * runs * len(LAWS)
    # The floor: every run-law's steps at the libm floor's cost, spread over the cores.
    cores = os.cpu_count() or 1
    steps = int(round(base.scenario.duration / base.scenario.dt)) + 1
    floor_s = runs * len(LAWS) * steps * libm_floor_s() / STEPS / cores
    return {**_breakdown(base, spec), 'study_1000_runs_s': result.wall_s,
            'study_floor_s': floor_s, 'study_over_floor': result.wall_s / floor_s,
            'study_cores': cores,
            'study_runs': runs, 'study_laws': len(LAWS),
            'study_serial_estimate_s': serial,
            'study_speedup_vs_serial': serial / result.wall_s,
            'study_serial_note': f'serial = mean time of simulate() over {serial_runs} runs '
                                 f'per law, extrapolated to {runs} runs x {len(LAWS)} laws'}
