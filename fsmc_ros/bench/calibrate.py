"""
The offline part of ``fsmc calibrate`` (identify, tune, the choice of gains), timed.

The robot waits while it runs: :func:`bench_calibrate_offline` takes a 60 s excitation log
of ``config/real_base.yaml`` (the excitation sequence open loop on the base model, as
``fsmc sim --excite`` writes it), then runs what calibrate runs on it with calibrate's
default budget: ``identify`` (structure selection included), ``tune`` on the identified
base, the choice of gains (the tune's finalists and the config's, each predicted with the
identified model's own error as noise over calibrate's seeds) and the noise-free predictions
of the config's and the chosen gains.
"""

from __future__ import annotations

import time
from typing import Any


def bench_calibrate_offline(duration: float = 60.0, budget: int | None = None,
                            runs: int | None = None) -> dict[str, Any]:
    """Wall times [s] of calibrate's offline steps on a 60 s log of real_base.yaml."""
    from fsmc_ros.studies.calibration import choose_gains, DEFAULT_BUDGET, DEFAULT_RUNS, \
        predict
    from fsmc_ros.core.config import load_config
    from fsmc_ros.core.excitation import Excitation, open_loop_log
    from fsmc_ros.core.identify import identify
    from fsmc_ros.studies.tune import tune
    config = load_config('real_base.yaml')
    margin = 0.6   # calibrate's default limits: 0.6 of the config's
    excitation = Excitation(v_max=margin * min(config.limits.v_max, config.base.v_max),
                            omega_max=margin * min(config.limits.omega_max,
                                                   config.base.omega_max),
                            duration=duration, seed=0)
    log = open_loop_log(config, excitation)
    budget = DEFAULT_BUDGET if budget is None else budget
    runs = DEFAULT_RUNS if runs is None else runs
    t0 = time.perf_counter()
    identified = identify([log], config)
    t1 = time.perf_counter()
    tuned = tune(identified.config, budget=budget, runs=runs, validation_runs=runs,
                 progress=False)
    t2 = time.perf_counter()
    run_s = config.scenario.duration
    # as calibrate: every candidate predicted with the residual, then both noise-free
    choice = choose_gains(identified.config, tuned, run_s, identified)
    for config_ in (identified.config, choice['config']):
        predict(config_, run_s)
    t3 = time.perf_counter()
    return {'calibrate_offline_s': t3 - t0, 'calibrate_identify_s': t1 - t0,
            'calibrate_tune_s': t2 - t1, 'calibrate_predict_s': t3 - t2,
            'calibrate_budget': budget, 'calibrate_runs': runs,
            'calibrate_candidates': len(choice['candidates']),
            'calibrate_fit_v_percent': identified.fit_percent_v,
            'calibrate_fit_omega_percent': identified.fit_percent_omega}
