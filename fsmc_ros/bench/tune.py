"""
Benchmark of ``fsmc tune``: an evaluation's cost, and the whole tuning, thorough against fast.

Two groups of figures: cost evaluations per second (one = 200 runs of 10 s of the paper's
robot), and ``fsmc tune --config config/real_base.yaml`` as it runs by default, with the
first release's search (``--search thorough``) and with the fast one, one after the other
in this run: wall and CPU time of each, their ratio, and both searches' validation cost J
(the same validation runs) with its standard error over the runs.
"""

from __future__ import annotations

import os
import resource
import time
from typing import Any

from fsmc_ros.core.config import load_config
from fsmc_ros.studies.cluster import Executor
from fsmc_ros.studies.study import draw_samples
from fsmc_ros.studies.tune import (cost_scales, DEFAULT_BUDGET, DEFAULT_RUNS,
                                   DEFAULT_VALIDATION_RUNS, Evaluator, study_settings, tune,
                                   TUNED_GAINS)


def bench_tune(runs: int = 200, evaluations: int = 2) -> dict[str, Any]:
    """Return the evaluation figures (:func:`bench_evaluation`) and the two searches'."""
    return {**bench_evaluation(runs, evaluations), **bench_searches()}


def bench_evaluation(runs: int = 200, evaluations: int = 2) -> dict[str, Any]:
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


def _cpu_s() -> float:
    """CPU time [s] of this process and of its children that have ended (the workers)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def bench_searches(config: str = 'real_base.yaml', seed: int = 0) -> dict[str, Any]:
    """
    ``fsmc tune --config config/real_base.yaml`` with each search, in this process, in turn.

    The defaults of ``fsmc tune`` (budget, runs, validation runs, seed 0, one local worker
    process per CPU), the thorough search first. Wall time, CPU time (this process and its
    worker processes, which end with each tuning), the validation cost J of each search's
    gains (the same validation runs) and its standard error over the runs: the thorough
    search's J minus the fast one's, over that error, says whether they differ beyond the
    validation seed's noise.
    """
    cfg = load_config(config)
    out: dict[str, Any] = {'tune_search_load_average': os.getloadavg()[0]}
    for search, suffix in (('thorough', '_before'), ('fast', '')):
        load = os.getloadavg()[0]
        c0, t0 = _cpu_s(), time.perf_counter()
        result = tune(cfg, budget=DEFAULT_BUDGET, runs=DEFAULT_RUNS,
                      validation_runs=DEFAULT_VALIDATION_RUNS, seed=seed, progress=False,
                      search=search)
        wall, cpu = time.perf_counter() - t0, _cpu_s() - c0
        summary = result.summary()
        law = summary['laws'][result.best]
        out.update({f'tune_wall_s{suffix}': wall, f'tune_cpu_s{suffix}': cpu,
                    f'tune_load_average{suffix}': load,
                    f'tune_evaluations{suffix}': law['evaluations'],
                    f'tune_validation_cost{suffix}': summary['validation_cost_after'],
                    f'tune_validation_cost_se{suffix}':
                        summary['validation_after']['cost_se'],
                    f'tune_training_cost{suffix}': law['training_after']['cost']})
        out['tune_validation_cost_config'] = summary['validation_cost_before']
    out['tune_speedup'] = out['tune_wall_s_before'] / out['tune_wall_s']
    out['tune_cpu_speedup'] = out['tune_cpu_s_before'] / out['tune_cpu_s']
    se = max(out['tune_validation_cost_se_before'], out['tune_validation_cost_se'])
    out['tune_validation_cost_change_over_se'] = \
        (out['tune_validation_cost'] - out['tune_validation_cost_before']) / se
    out['tune_search_note'] = (f'fsmc tune --config config/{config} (seed {seed}, at most '
                               f'{DEFAULT_BUDGET} evaluations x {DEFAULT_RUNS} runs, '
                               f'{DEFAULT_VALIDATION_RUNS} validation runs), --search '
                               f'thorough (*_before) then fast, {os.cpu_count()} local '
                               f'processes')
    return out
