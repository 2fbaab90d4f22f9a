"""
The Monte-Carlo study on the MuJoCo plant (``plant.model: mujoco``, ``fsmc study``).

The runs draw what the study draws for a velocity base (initial errors, disturbance shape,
amplitude and timing, odometry noise: :func:`fsmc_ros.studies.study.draw_samples`) and,
with ``--base-errors physics``, the world of the robot (:class:`PhysicsRanges`): the
ground's friction, a payload (mass and offset) and a slope (inclination and direction). Each
run is one physics simulation (:func:`fsmc_ros.physics.simulation.simulate`) per law, in
chunks of runs spread over the local processes or a Dask cluster as the model study's; the
draws depend on the seed alone, so the numbers do not depend on where they ran.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from typing import Any
from collections.abc import Sequence

import numpy as np

from fsmc_ros.core.batch import BatchSpec
from fsmc_ros.core.params import Config, DisturbanceParams
from fsmc_ros.core.progress import ProgressBar
from fsmc_ros.studies.cluster import chunks, Executor, report_progress
from fsmc_ros.core.params import LAWS
from fsmc_ros.studies.study import (draw_samples, run_success, study_setup, StudyRanges,
                                    StudyResult)

# runs per task: a physics run takes seconds, so small tasks keep every process busy
PHYSICS_CHUNK_RUNS = 4


@dataclasses.dataclass(frozen=True)
class PhysicsRanges:
    """What ``--base-errors physics`` draws, uniformly, for every run."""

    friction: tuple[float, float] = (0.5, 1.0)       # physics.friction
    payload_share: tuple[float, float] = (0.0, 0.4)  # payload mass / robot.mass
    payload_offset: float = 0.1                      # [m] payload x and y in [-r, r]
    slope: tuple[float, float] = (0.0, 0.07)         # [rad] (0-4 degrees)

    def describe(self) -> dict[str, Any]:
        """Return the ranges as a JSON-ready dict."""
        return {f'physics_{f.name}': getattr(self, f.name) for f in dataclasses.fields(self)}


def draw_physics(runs: int, seed: int, base: Config,
                 ranges: PhysicsRanges = PhysicsRanges()) -> dict[str, np.ndarray]:
    """
    Draw the physics parameters of ``runs`` runs from ``seed`` (dotted name -> array).

    A stream of its own (the seed and 26), so the other draws are those of the same seed
    without ``--base-errors physics``.
    """
    rng = np.random.default_rng([seed, 26])
    n = runs
    payload = base.robot.mass * rng.uniform(*ranges.payload_share, n)
    off = rng.uniform(-ranges.payload_offset, ranges.payload_offset, (n, 2))
    return {'physics.friction': rng.uniform(*ranges.friction, n),
            'physics.payload_mass': payload,
            'physics.payload_offset_x': off[:, 0], 'physics.payload_offset_y': off[:, 1],
            'physics.slope': rng.uniform(*ranges.slope, n),
            'physics.slope_direction': rng.uniform(-math.pi, math.pi, n)}


def physics_world(config: Config, draws: dict[str, np.ndarray], i: int) -> Config:
    """Return ``config`` in the world of run i of ``draws`` (:func:`draw_physics`)."""
    z = config.physics.payload_offset[2]
    dotted = {k.replace('.', '__'): float(v[i]) for k, v in draws.items()
              if not k.startswith('physics.payload_offset')}
    dotted['physics__payload_offset'] = [float(draws['physics.payload_offset_x'][i]),
                                         float(draws['physics.payload_offset_y'][i]), z]
    return config.with_values(**dotted)


def physics_run_config(base: Config, spec: BatchSpec, draws: dict[str, np.ndarray] | None,
                       i: int) -> Config:
    """Return the Config of run i: the study's draws and, if any, the physics draws."""
    config = spec.run_config(base, i)
    return physics_world(config, draws, i) if draws else config


def _physics_chunk(task: tuple[Config, BatchSpec, Any, list[str], int, int]
                   ) -> dict[str, list[dict[str, Any]]]:
    """Per law, the metrics of runs lo..hi-1 (a task of :class:`cluster.Executor`)."""
    from fsmc_ros.physics.simulation import simulate
    base, spec, draws, laws, lo, hi = task
    out: dict[str, list[dict[str, Any]]] = {law: [] for law in laws}
    for i in range(lo, hi):
        config = physics_run_config(base, spec, draws, i)
        for law in laws:
            out[law].append(simulate(config.with_values(kinematic__law=law)).metrics())
        report_progress((i + 1 - lo) / max(hi - lo, 1))
    return out


def run_physics_study(runs: int = 50, seed: int = 0, duration: float | None = None,
                      dt: float | None = None, laws: Sequence[str] = LAWS,
                      config: Config | None = None, trajectory: str = 'sine',
                      reference: str = 'consistent', ranges: StudyRanges | None = None,
                      jobs: int | None = None, progress: bool = True,
                      scheduler: str | None = None, physics_errors: bool = False,
                      physics_ranges: PhysicsRanges | None = None) -> StudyResult:
    """
    Run the study of a MuJoCo ``config`` for every law (the arguments of ``run_study``).

    ``physics_errors``: also draw the robot's world (``physics_ranges``, default
    :class:`PhysicsRanges`).
    """
    base, ranges = study_setup(config, laws, duration, dt, trajectory, reference, ranges,
                               physics_errors=physics_errors)
    if base.plant.model != 'mujoco':
        raise ValueError('run_physics_study: needs a MuJoCo config (plant.model: mujoco)')
    physics = physics_errors
    samples = draw_samples(runs, seed, base, ranges)
    prange = physics_ranges or PhysicsRanges()
    draws = draw_physics(runs, seed, base, prange) if physics else None
    if draws:
        samples.columns.update({k.replace('.', '_'): v for k, v in draws.items()})
    laws = list(laws)
    tasks = [(base, samples.spec, draws, laws, part.start, part.stop)
             for part in chunks(runs, PHYSICS_CHUNK_RUNS)]
    jobs = min(len(tasks), os.cpu_count() or 1) if jobs is None else max(1, jobs)
    t0 = time.perf_counter()
    bar = ProgressBar(len(tasks), f'study {runs} physics runs x {len(laws)} laws') \
        if progress else None
    with Executor(scheduler, jobs) as executor:
        outputs = executor.map(_physics_chunk, tasks, bar.callback if bar is not None else None)
    if bar is not None:
        bar.update(len(tasks))
        bar.close()
    wall = time.perf_counter() - t0
    channels = (DisturbanceParams.KINEMATIC if base.plant.commands_velocity
                else DisturbanceParams.DYNAMIC)
    windows = samples.spec.windows(channels)
    metrics = {law: [m for out in outputs for m in out[law]] for law in laws}
    success = {law: np.array([run_success(m, w, ranges.recovery)
                              for m, w in zip(rows, windows)]) for law, rows in metrics.items()}
    sc = base.scenario
    described = ranges.describe()
    if physics:
        described.update(prange.describe())
    settings = {'runs': runs, 'seed': seed, 'duration_s': sc.duration, 'dt_s': sc.dt,
                'plant_model': base.plant.model, 'actuation': base.plant.actuation,
                'mjcf': base.plant.mjcf, 'trajectory': sc.trajectory,
                'reference': sc.reference, 'laws': laws, 'threshold_m': sc.threshold,
                'ranges': described}
    return StudyResult(samples, metrics, success, settings, wall)
