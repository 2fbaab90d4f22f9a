"""
Benchmarks of the MuJoCo plant (``plant.model: mujoco``): speed, the engine's share, realtime.

- :func:`bench_physics_sim`: 60 s of each shipped robot (``config/mujoco_paper_robot.yaml``:
  1 kHz control and physics, the paper's whole chain interpreted; ``config/mujoco_skid_steer.
  yaml``: 50 Hz control, 1 kHz physics) against real time, and the share of the run spent in
  ``mj_step``: the same number of engine steps, in the same calls, timed alone on the same
  robot, over the whole run (the rest is the package's own per-step work: controllers,
  odometry, recording);
- :func:`bench_physics_realtime`: the realtime graph on the MuJoCo skid steer (50 Hz
  odometry): the share of periods whose command came late, as for the other plants.
"""

from __future__ import annotations

import time
from typing import Any

ROBOTS = {'paper_robot': 'mujoco_paper_robot.yaml', 'skid_steer': 'mujoco_skid_steer.yaml'}
BENCH_DOMAIN_ID = 59


def _engine_alone(config: Any, steps: int) -> float:
    """Wall time [s] of the run's engine steps alone: ``steps`` control steps of mj_step."""
    import mujoco
    from fsmc_ros.physics.plant import MujocoPlant
    plant = MujocoPlant(config)
    plant.reset(0.0, 0.0, 0.0)
    m, d, n = plant.model, plant.data, plant.substeps
    d.ctrl[:] = 0.1   # rolling: contacts as in a run
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(m, d, n)
    return time.perf_counter() - t0


def bench_physics_sim(duration: float = 60.0, repeats: int = 2) -> dict[str, Any]:
    """Realtime factor of 60 s of each shipped robot, and mj_step's share of the run."""
    from fsmc_ros.core.config import load_config
    from fsmc_ros.physics.simulation import simulate
    out: dict[str, Any] = {}
    for name, path in ROBOTS.items():
        config = load_config(path, {'scenario.duration': duration})
        simulate(config.with_values(scenario__duration=0.1))   # build the fuzzy surface once
        best = float('inf')
        for _ in range(repeats):
            t0 = time.perf_counter()
            simulate(config)
            best = min(best, time.perf_counter() - t0)
        steps = int(round(duration / config.scenario.dt))
        engine = min(_engine_alone(config, steps) for _ in range(repeats))
        out[f'physics_sim_realtime_factor_{name}'] = duration / best
        out[f'physics_sim_60s_wall_s_{name}'] = best
        out[f'physics_mj_step_share_{name}'] = engine / best
        out[f'physics_hz_{name}'] = 1.0 / config.physics.timestep
        out[f'physics_control_hz_{name}'] = 1.0 / config.scenario.dt
    return out


def bench_physics_realtime(duration: float = 10.0) -> dict[str, Any]:
    """Share of the MuJoCo skid steer's 50 Hz periods whose /cmd_vel came late (realtime)."""
    from fsmc_ros.bench.nodes import _plant_figures
    from fsmc_ros.core.config import load_config
    from fsmc_ros.graph import run_graph
    config = load_config(ROBOTS['skid_steer'], {'scenario.duration': duration})
    result = run_graph(config, 'realtime', domain_id=BENCH_DOMAIN_ID,
                       node_params={'simulated_plant': {'diagnostic_period': 0.25}})
    figures = _plant_figures(result.diagnostics)
    periods = int(figures.get('periods', '0'))
    missed = int(figures.get('missed periods', '0'))
    return {'physics_realtime_missed_period_share': missed / periods if periods
            else float('nan'),
            'physics_realtime_periods': periods}
