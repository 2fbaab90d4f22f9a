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


def predict(config: Any, duration: float) -> tuple[dict[str, Any], dict[str, Any]]:
    """Simulate the validation run of ``config`` (no disturbance); its metrics and series."""
    from fsmc_ros.core.metrics import compute_metrics
    from fsmc_ros.core.simulation import metric_series, simulate
    run = config.with_values(scenario__duration=duration, **NO_DISTURBANCE)
    sim = simulate(run)
    # as measured on the robot: from its odometry, not from a true pose
    series = {k: v for k, v in metric_series(sim.data, run).items()
              if k not in ('x_true', 'y_true', 'theta_true')}
    metrics = compute_metrics(series, (math.inf, math.inf), run.scenario.threshold)
    return metrics, series
