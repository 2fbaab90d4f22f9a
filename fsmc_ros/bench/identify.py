"""``fsmc bench --only identify``: fit the velocity base to a 60 s, 50 Hz log."""

from __future__ import annotations

import time
from typing import Any


def bench_identify(repeats: int = 2) -> dict[str, Any]:
    """Time :func:`fsmc_ros.core.identify.identify` on a 60 s, 50 Hz excitation log (warm)."""
    from fsmc_ros.core.config import load_config
    from fsmc_ros.core.excitation import Excitation, open_loop_log
    from fsmc_ros.core.identify import identify
    config = load_config('real_base.yaml', {
        'base.odometry': 'truth', 'base.delay_steps': 1, 'base.delay': 0.01,
        'base.wheel_time_constant': 0.08, 'base.v_gain': 0.95, 'base.omega_gain': 0.7,
        'base.v_bias': 0.01, 'base.omega_bias': -0.03, 'scenario.dt': 0.02})
    log = open_loop_log(config, Excitation(v_max=0.4, omega_max=1.2, duration=60.0, seed=1))
    identify([log], config, model='first_order')  # compile the replay (cached on disk)
    best = float('inf')
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = identify([log], config, model='first_order')  # today's figure
        best = min(best, time.perf_counter() - t0)
    # the richest structure (second order, breakaway, drift) forced, on a base that has it
    rich = load_config('real_base.yaml', {
        'base.odometry': 'truth', 'base.delay_steps': 1, 'base.v_natural_frequency': 12.0,
        'base.v_damping': 0.25, 'base.omega_natural_frequency': 9.0, 'base.omega_damping': 0.4,
        'base.omega_breakaway': 0.15, 'base.omega_kinetic': 0.06, 'base.drift_x': 0.03,
        'base.drift_y': -0.02, 'base.v_gain': 0.95, 'base.omega_gain': 0.7,
        'scenario.dt': 0.02})
    rich_log = open_loop_log(rich, Excitation(v_max=0.4, omega_max=1.2, duration=60.0,
                                              seed=1))
    richest = 'second_order+breakaway+drift'
    t0 = time.perf_counter()
    rich_result = identify([rich_log], rich, model=richest)
    richest_s = time.perf_counter() - t0
    # what fsmc identify does by default: all eight structures, chosen by BIC; in one
    # process, then with the two subtrees fitted side by side (one worker per CPU)
    t0 = time.perf_counter()
    identify([rich_log], rich, jobs=1)
    serial_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    chosen = identify([rich_log], rich)
    all_s = time.perf_counter() - t0
    return {'identify_60s_log_s': best, 'identify_60s_log_samples': result.samples,
            'identify_60s_fit_percent_omega': result.fit_percent_omega,
            'identify_60s_log_richest_s': richest_s,
            'identify_60s_richest_fit_percent_omega': rich_result.fit_percent_omega,
            'identify_60s_all_structures_s': all_s,
            'identify_60s_all_structures_one_process_s': serial_s,
            'identify_60s_all_structures_speedup': serial_s / all_s,
            'identify_60s_all_structures_chosen': chosen.structure}
