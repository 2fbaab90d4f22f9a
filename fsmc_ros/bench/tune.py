"""Benchmark of ``fsmc tune``: cost evaluations per second (one = 200 runs of 10 s)."""

from __future__ import annotations

import os
import time
from typing import Any

from fsmc_ros.core.config import load_config
from fsmc_ros.studies.cluster import Executor
from fsmc_ros.studies.study import draw_samples
from fsmc_ros.studies.tune import cost_scales, Evaluator, study_settings, TUNED_GAINS


def bench_tune(runs: int = 200, evaluations: int = 2) -> dict[str, Any]:
    """
    Cost evaluations per second of the tuning, each a batch of ``runs`` runs of 10 s.

    The paper's torque robot at dt = 1 ms (``config/paper.yaml``) over the study's
    distribution, ``evaluations`` gain sets evaluated together as in one generation of the
    differential evolution, on the local worker processes (one per CPU, warmed by a short
    evaluation first, as after a tuning's first generation). The load average
    at the start is reported beside it: the machine may be shared.
    """
    load = os.getloadavg()[0]
    config = load_config()
    _, dt, ranges = study_settings(config)
    base = config.with_values(scenario__duration=10.0, scenario__dt=dt)
    samples = draw_samples(runs, 0, base, ranges)
    law = base.kinematic.law
    gains = [float(getattr(base.kinematic, n)) for n in TUNED_GAINS[law]]
    sets = [[g * (1.0 + 0.1 * j) for g in gains] for j in range(evaluations)]
    jobs = os.cpu_count() or 1
    scales = cost_scales(base, ranges)
    with Executor(None, jobs) as executor:
        # Warm the workers as a tuning's first generation does (fuzzy surface, imports).
        short = base.with_values(scenario__duration=0.01)
        Evaluator(short, law, draw_samples(4, 0, short, ranges), ranges.recovery, scales,
                  executor, screen=False).evaluate([gains] * jobs)
        ev = Evaluator(base, law, samples, ranges.recovery, scales, executor, screen=False)
        t0 = time.perf_counter()
        ev.evaluate(sets)
        wall = time.perf_counter() - t0
    return {'tune_evaluations_per_s': evaluations / wall,
            'tune_evaluation_s': wall / evaluations,
            'tune_bench_load_average': load,
            'tune_bench_note': f'one evaluation = {runs} runs of 10 s at dt = {dt:g} s '
                               f'({law} law, paper robot), {jobs} local processes; load '
                               f'average {load:.2f} at the start'}
