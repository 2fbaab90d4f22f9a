"""
What ``fsmc calibrate`` computes without the robot: its defaults and the run predictions.

Shared by the command (:mod:`fsmc_ros.commands.calibrate`) and its benchmark
(:mod:`fsmc_ros.bench.calibrate`).
"""

from __future__ import annotations

import math
from typing import Any

# the tune's budget: evaluations x runs per evaluation (fsmc tune's defaults)
DEFAULT_BUDGET, DEFAULT_RUNS = 400, 200
# a robot has no scheduled disturbance: the predictions of its runs neither
NO_DISTURBANCE = {f'disturbance__{c}__amplitude': 0.0
                  for c in ('dv', 'domega', 'r_v', 'r_omega')}


# the seeds of a prediction with the model's own error (predict_residual)
RESIDUAL_SEEDS = 5


def predict(config: Any, duration: float, disturbance: dict[str, Any] | None = None
            ) -> tuple[dict[str, Any], dict[str, Any]]:
    """
    Simulate the validation run of ``config``; its metrics and series.

    No disturbance, or the overrides ``disturbance`` (``Identification.disturbance``: the
    model's own error as noise).
    """
    from fsmc_ros.core.metrics import compute_metrics
    from fsmc_ros.core.simulation import metric_series, simulate
    run = config.with_values(scenario__duration=duration, **NO_DISTURBANCE)
    if disturbance:
        run = run.with_values(**disturbance)
    sim = simulate(run)
    # as measured on the robot: from its odometry, not from a true pose
    series = {k: v for k, v in metric_series(sim.data, run).items()
              if k not in ('x_true', 'y_true', 'theta_true')}
    metrics = compute_metrics(series, (math.inf, math.inf), run.scenario.threshold)
    return metrics, series


def predict_residual(config: Any, duration: float, identified: Any,
                     seeds: int = RESIDUAL_SEEDS) -> dict[str, Any]:
    """
    Predict the validation run with the identified model's own error as noise.

    ``identified`` is the :class:`~fsmc_ros.core.identify.Identification` (its ``residual``
    becomes ``disturbance.dv``, ``domega``); one run per seed 0 .. seeds - 1. Return
    ``metrics`` (each metric's median over the seeds), ``spread`` ({metric: [min, max]}),
    ``steady`` (each seed's steady error), ``seeds`` and ``series`` (the run of the median
    steady error).
    """
    return predict_residual_many([config], duration, identified, seeds, jobs=1)[0]


def _predict_task(task: tuple[Any, float, dict[str, Any]]) -> Any:
    return predict(*task)


def predict_residual_many(configs: list[Any], duration: float, identified: Any,
                          seeds: int = RESIDUAL_SEEDS, jobs: int | None = None
                          ) -> list[dict[str, Any]]:
    """
    :func:`predict_residual` of each config, the runs spread over ``jobs`` processes.

    ``jobs`` None: one per CPU. The workers are forked once the parent has run the first
    config's first seed (the simulation's kernel loaded or compiled here, not in each).
    """
    import os
    tasks = [(c, duration, identified.disturbance(seed)) for c in configs
             for seed in range(seeds)]
    jobs = (os.cpu_count() or 1) if jobs is None else max(1, int(jobs))
    runs = [_predict_task(tasks[0])]
    if jobs > 1 and len(tasks) > 2:
        from fsmc_ros.core.workers import fork_pool
        with fork_pool(min(jobs, len(tasks) - 1)) as pool:
            runs += pool.map(_predict_task, tasks[1:])
    else:
        runs += [_predict_task(t) for t in tasks[1:]]
    return [_summary(runs[k * seeds:(k + 1) * seeds], seeds) for k in range(len(configs))]


def _summary(runs: list[tuple[dict[str, Any], dict[str, Any]]], seeds: int) -> dict[str, Any]:
    """Each metric's median and spread over the seeds' runs, and the median run's series."""
    import statistics
    metrics: dict[str, Any] = {}
    spread: dict[str, list[float]] = {}
    for key, value in runs[0][0].items():
        values = [m.get(key) for m, _ in runs]
        if isinstance(value, bool) or not all(isinstance(v, (int, float)) and
                                              math.isfinite(v) for v in values):
            metrics[key] = value if all(v == value for v in values) else None
            continue
        metrics[key] = float(statistics.median(values))
        spread[key] = [float(min(values)), float(max(values))]
    steady = [m.get('steady_position_error') for m, _ in runs]
    order = sorted(range(seeds), key=lambda i: steady[i] if steady[i] is not None else math.inf)
    return {'metrics': metrics, 'spread': spread, 'steady': steady, 'seeds': seeds,
            'series': runs[order[seeds // 2]][1]}


# the tune's finalists predicted on the validation run: at most this many, and only those
# whose training cost J is within NEAR_BEST_SE of its standard errors of the best's
MAX_FINALISTS = 4
NEAR_BEST_SE = 2.0


def choose_gains(base: Any, result: Any, duration: float, identified: Any,
                 max_finalists: int = MAX_FINALISTS) -> dict[str, Any]:
    """
    Pick the gains predicted best on the validation run: the tune's finalists or the config's.

    ``base`` is the identified base with the config's own law and gains, ``result`` the
    :class:`~fsmc_ros.studies.tune.TuneResult` on it. The tune ranks gains by its cost J over
    the study's scenarios; the validation run is one trajectory whose steady error the
    robot's user reads. Among the tune's last population within :data:`NEAR_BEST_SE`
    standard errors of its best J (as good on the scenarios, within their noise) and the
    config's own gains, the one with the lowest steady error predicted with the model's own
    error (:func:`predict_residual`) is chosen; a tie goes to the tune's order, the config
    last. Return ``candidates`` (name, law, gains, training cost, prediction), ``chosen``
    (its index) and ``config`` (the chosen gains on ``base``).
    """
    law = result.best
    tuning = result.laws[law]
    best = tuning.finalists[0]
    se = best['cost_se'] if math.isfinite(best['cost_se']) else 0.0
    near = [f for f in tuning.finalists if f['cost'] <= best['cost'] + NEAR_BEST_SE * se]
    candidates = []
    for k, f in enumerate(near[:max(1, max_finalists)]):
        config = base.with_values(kinematic__law=law,
                                  **{f'kinematic__{n}': g for n, g in f['gains'].items()})
        candidates.append({'name': 'tuned' if k == 0 else f'tuned #{k + 1}', 'law': law,
                           'gains': dict(f['gains']), 'training_cost': f['cost'],
                           'config': config})
    own = base.kinematic.law
    from fsmc_ros.studies.tune import TUNED_GAINS
    candidates.append({'name': 'config', 'law': own,
                       'gains': {n: float(getattr(base.kinematic, n)) for n in TUNED_GAINS[own]},
                       'training_cost': None, 'config': base})
    got = predict_residual_many([c['config'] for c in candidates], duration, identified)
    for c, prediction in zip(candidates, got):
        c['prediction'] = prediction
    steady = [c['prediction']['metrics'].get('steady_position_error') for c in candidates]
    chosen = min(range(len(candidates)), key=lambda i: (
        steady[i] if steady[i] is not None and math.isfinite(steady[i]) else math.inf, i))
    return {'candidates': candidates, 'chosen': chosen,
            'config': candidates[chosen]['config']}
