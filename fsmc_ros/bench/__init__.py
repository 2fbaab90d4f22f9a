"""
The benchmarks, all in this package: ``fsmc bench`` runs :data:`BENCHMARKS`.

``bag`` (decode and recorder), ``nodes`` (callbacks, latency, realtime and lockstep graph),
``study`` (the Monte-Carlo study), ``kernel`` (the compiled loop: warm, cold process,
compile), ``first_run`` (a fresh install's first runs against its second ones); the fuzzy
surface is here.

Each benchmark is a function returning a flat dict of figures; ratios are always taken
against a reference measured in the same run on the same machine.
"""

from __future__ import annotations

import time
from typing import Any
from collections.abc import Callable

import numpy as np


def bench_simulation() -> dict[str, Any]:
    """10 s of the closed loop at dt = 1 ms: compiled, interpreted, the libm floor."""
    from fsmc_ros.bench.kernel import bench_kernel_sim
    figures = bench_kernel_sim()
    # Interpreter speed, to read the figure on another machine: one float loop iteration.
    t0 = time.perf_counter()
    x = 0.0
    for _ in range(100000):
        x = x + 0.5 * x - 0.25
    figures['python_float_loop_ns'] = (time.perf_counter() - t0) / 100000 * 1e9
    return figures


def bench_fuzzy(points: int = 300) -> dict[str, Any]:
    """Control surface vs scikit-fuzzy's ControlSystemSimulation.compute, same points."""
    from fsmc_ros.core.fuzzy import FuzzyGain
    fz = FuzzyGain()
    p = fz.params
    rng = np.random.default_rng(0)
    pts = rng.uniform([-p.s2_range, -p.s2_dot_range], [p.s2_range, p.s2_dot_range],
                      (points, 2)).tolist()
    sim = fz.skfuzzy_simulation()
    t0 = time.perf_counter()
    for a, b in pts:
        fz.skfuzzy_compute(sim, a, b)
    t_sk = (time.perf_counter() - t0) / points
    g = fz.g
    reps = 200
    t0 = time.perf_counter()
    for _ in range(reps):
        for a, b in pts:
            g(a, b)
    t_surface = (time.perf_counter() - t0) / (points * reps)
    return {'fuzzy_surface_us': t_surface * 1e6, 'fuzzy_skfuzzy_us': t_sk * 1e6,
            'fuzzy_speedup_vs_skfuzzy': t_sk / t_surface}


def bench_bag_decode() -> dict[str, Any]:
    """Time decoding for analysis: this package, rosbags, mcap_ros2 on one 1 h, 100 Hz bag."""
    import tempfile
    from fsmc_ros.bench.bag import bench_decode
    with tempfile.TemporaryDirectory(prefix='fsmc_bench_') as tmp:
        return bench_decode(tmp)


def bench_recorder() -> dict[str, Any]:
    """Count what the recorder keeps of a 1 kHz publisher over localhost DDS."""
    import tempfile
    from fsmc_ros.bench.bag import bench_recorder as run
    with tempfile.TemporaryDirectory(prefix='fsmc_bench_') as tmp:
        return run(seconds=5.0, rate_hz=1000.0, tmpdir=tmp)


def bench_path(poses: int = 10_000, repeats: int = 5) -> dict[str, Any]:
    """Parameterize a 10 000-pose route (a planner's dense path) within the limits."""
    from fsmc_ros.core.path import parameterize, waypoints_from_arrays
    from fsmc_ros.core.params import LimitParams
    s = np.linspace(0.0, 0.05 * poses, poses)  # [m] 5 cm apart, as a grid planner's
    xy = np.column_stack([s, 2.0 * np.sin(s / 4.0)])
    limits = LimitParams(v_max=0.5, omega_max=1.5, accel_v_max=1.0, accel_omega_max=3.0,
                         wheel_speed_max=20.0)
    best = float('inf')
    for _ in range(repeats):
        t0 = time.perf_counter()
        parameterize(waypoints_from_arrays(xy), limits=limits, v_cruise=0.5)
        best = min(best, time.perf_counter() - t0)
    return {'path_parameterize_10k_ms': best * 1e3}


def _lazy(module: str, name: str) -> Callable[[], dict[str, Any]]:
    """Return a benchmark that imports its module only when it runs (rclpy is slow)."""
    def run() -> dict[str, Any]:
        import importlib
        return getattr(importlib.import_module(module), name)()
    run.__doc__ = f'{module}.{name}'
    return run


def bench_velocity_base(repeats: int = 3) -> dict[str, Any]:
    """10 s of config/real_base.yaml (velocity base, 50 Hz) against real time (best of)."""
    from fsmc_ros.core.config import load_config
    from fsmc_ros.core.simulation import simulate
    config = load_config('real_base.yaml', {'scenario.duration': 10.0})
    # build the fuzzy surface, compile or load the kernel once
    simulate(config.with_values(scenario__duration=0.1), engine='compiled')
    best = float('inf')
    for _ in range(repeats):
        t0 = time.perf_counter()
        simulate(config, engine='compiled')
        best = min(best, time.perf_counter() - t0)
    return {'velocity_base_sim_10s_wall_s': best,
            'velocity_base_sim_realtime_factor': 10.0 / best}


BENCHMARKS: dict[str, Callable[[], dict[str, Any]]] = {
    'sim': bench_simulation,
    'sim_cold': _lazy('fsmc_ros.bench.kernel', 'bench_cold_process'),
    'kernel_compile': _lazy('fsmc_ros.bench.kernel', 'bench_kernel_compile'),
    'first_run': _lazy('fsmc_ros.bench.first_run', 'bench_first_run'),
    'velocity_base_sim': bench_velocity_base,
    'fuzzy': bench_fuzzy,
    'nodes_messages': _lazy('fsmc_ros.bench.nodes', 'bench_message_costs'),
    'nodes_callback': _lazy('fsmc_ros.bench.nodes', 'bench_controller_callback'),
    'nodes_latency': _lazy('fsmc_ros.bench.nodes', 'bench_odom_to_cmd_latency'),
    'nodes_realtime': _lazy('fsmc_ros.bench.nodes', 'bench_realtime_missed_periods'),
    'nodes_lockstep': _lazy('fsmc_ros.bench.nodes', 'bench_lockstep'),
    # the live view's cost to the control path (fsmc bench --only live_view)
    'live_view': _lazy('fsmc_ros.bench.nodes', 'bench_live_view_latency'),
    'bag_decode': bench_bag_decode,
    'recorder': bench_recorder,
    'study': _lazy('fsmc_ros.bench.study', 'bench_study'),
    'tune': _lazy('fsmc_ros.bench.tune', 'bench_tune'),
    'path': bench_path,
    'identify': _lazy('fsmc_ros.bench.identify', 'bench_identify'),
    # the MuJoCo plant: realtime factors, mj_step's share, the realtime graph on physics
    'physics_sim': _lazy('fsmc_ros.bench.physics', 'bench_physics_sim'),
    'physics_realtime': _lazy('fsmc_ros.bench.physics', 'bench_physics_realtime'),
    # fsmc calibrate's offline part (identify, tune, predictions) on a 60 s log
    'calibrate_offline': _lazy('fsmc_ros.bench.calibrate', 'bench_calibrate_offline'),
}
