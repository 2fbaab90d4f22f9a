"""
Routes in the studies: ``fsmc compare --path`` and ``fsmc study --path``.

Every law on one route (compare), and a Monte-Carlo study of arrival (study).

Both run :func:`~fsmc_ros.core.path_sim.simulate_path` (the tracking law, then the arrival
phase) and report the path metrics of :data:`~fsmc_ros.core.metrics.PATH_DEFINITIONS`.
The study draws, per run, an initial error of the robot against the start of the route and
the odometry noise, within :class:`~fsmc_ros.studies.study.StudyRanges` (those of a
velocity base for ``plant.model: velocity``); everything else is the config's (disturbances
included). The runs are independent single runs (the batch kernel has no arrival phase):
about a second each, so a path study is for tens of runs, not thousands.
"""

from __future__ import annotations

import dataclasses
import os
import time
from typing import Any
from collections.abc import Sequence

import numpy as np

from fsmc_ros.core.config import apply_overrides, load_config
from fsmc_ros.core.metrics import PATH_DEFINITIONS
from fsmc_ros.core.params import Config, LAWS
from fsmc_ros.core.path import load_waypoints, path_reference_from_config
from fsmc_ros.core.path_sim import PathRun
from fsmc_ros.physics.simulation import simulate_path
from fsmc_ros.studies.cluster import Executor
from fsmc_ros.studies.physics_study import draw_physics, physics_world, PhysicsRanges
from fsmc_ros.studies.study import base_class_draws, StudyRanges

PATH_COMPARE_KEYS = ('goal_reached_s', 'final_position_error', 'final_speed',
                     'final_yaw_error', 'mean_cross_track_error', 'max_cross_track_error',
                     'max_abs_v_c', 'max_abs_omega_c', 'tv_rate_v_c', 'tv_rate_omega_c')
PATH_SUMMARY_KEYS = ('goal_reached_s', 'final_position_error', 'mean_cross_track_error',
                     'max_cross_track_error')
PATH_SUCCESS_DEFINITION = (
    'goal reached (at rest within path.goal_tolerance of the goal, and within '
    'path.yaw_goal_tolerance of its heading where the route gives one) before '
    'path.goal_timeout after the reference stopped')


def compare_path_laws(path_file: str, config: Config | None = None,
                      laws: Sequence[str] = LAWS) -> dict[str, PathRun]:
    """
    Follow the route of ``path_file`` with every law (no initial error, as fsmc sim).

    ``config`` is the base (default config/paper.yaml; with ``fsmc compare``: --config and
    -p); the law is set over it.
    """
    base = config if config is not None else load_config()
    results = {}
    for law in laws:
        run_config = apply_overrides(base, {'kinematic.law': law}, 'compare')
        route = path_reference_from_config(load_waypoints(path_file), run_config)
        results[law] = simulate_path(run_config, route)
    return results


def path_compare_report(path_file: str, results: dict[str, PathRun]) -> dict[str, Any]:
    """Metrics of every law on the route, the route's length and duration."""
    first = next(iter(results.values()))
    return {'path': str(path_file), 'path_length_m': first.reference.length,
            'path_duration_s': first.reference.duration,
            'laws': {law: run.metrics() for law, run in results.items()},
            'definitions': {k: PATH_DEFINITIONS[k] for k in PATH_COMPARE_KEYS
                            if k in PATH_DEFINITIONS}}


@dataclasses.dataclass
class PathStudyResult:
    """Per-law path metrics and success of every run, with the drawn initial errors."""

    initial_errors: np.ndarray              # (runs, 3) [m, m, rad]
    noise: np.ndarray                       # (runs, 2) odometry noise std [m, rad]
    metrics: dict[str, list[dict[str, Any]]]
    settings: dict[str, Any]
    wall_s: float
    classes: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)  # base.* drawn

    def success(self, law: str) -> np.ndarray:
        """Whether each run of ``law`` reached the goal (:data:`PATH_SUCCESS_DEFINITION`)."""
        return np.array([m['goal_reached_s'] is not None for m in self.metrics[law]])

    def summary(self) -> dict[str, Any]:
        """Success rates and metric distributions per law (JSON-ready)."""
        from fsmc_ros.studies.study import _distribution
        laws: dict[str, Any] = {}
        for law, rows in self.metrics.items():
            ok = self.success(law)
            dist = {}
            for key in PATH_SUMMARY_KEYS:
                values = np.array([r[key] for r in rows if r.get(key) is not None], float)
                dist[key] = _distribution(values, len(rows))
            laws[law] = {'runs': len(rows), 'successes': int(ok.sum()),
                         'success_rate': float(ok.mean()), 'metrics': dist}
        return {'settings': self.settings, 'laws': laws, 'wall_s': self.wall_s,
                'definitions': {'success': PATH_SUCCESS_DEFINITION,
                                **{k: PATH_DEFINITIONS[k] for k in PATH_SUMMARY_KEYS}}}


def _path_runs(task: Any) -> list[dict[str, Any]]:
    """All runs of one law (a worker process)."""
    path_file, base, law, errors, noise, classes, physics = task
    config = base.with_values(kinematic__law=law)
    route = path_reference_from_config(load_waypoints(path_file), config)
    rows = []
    for i, (e, (n_xy, n_th)) in enumerate(zip(errors, noise)):
        drawn = {f'base__{k}': float(v[i]) for k, v in classes.items()}
        cfg = config.with_values(plant__odom_noise_xy=float(n_xy),
                                 plant__odom_noise_theta=float(n_th),
                                 plant__noise_seed=i + 1, **drawn)
        if physics:
            cfg = physics_world(cfg, physics, i)
        rows.append(simulate_path(cfg, route, initial_error=tuple(float(v) for v in e))
                    .metrics())
    return rows


def run_path_study(path_file: str, runs: int = 20, seed: int = 0,
                   laws: Sequence[str] = LAWS, config: Config | None = None,
                   ranges: StudyRanges | None = None,
                   jobs: int | None = None,
                   scheduler: str | None = None,
                   base_errors: bool = False, physics_errors: bool = False,
                   physics_ranges: PhysicsRanges | None = None) -> PathStudyResult:
    """
    Follow the route ``runs`` times per law from drawn initial errors; see the module doc.

    ``base_errors`` (a velocity base) also draws each run's base from the classes of
    :class:`~fsmc_ros.studies.study.StudyRanges` (turn and speed gains, centre of rotation,
    deadband, biases), after the other draws. One task per law, run here, in ``jobs`` local
    processes or on the Dask cluster of ``scheduler`` (:mod:`fsmc_ros.studies.cluster`): the
    same numbers wherever. ``physics_errors`` (a MuJoCo plant) draws each run's world
    instead (:class:`~fsmc_ros.studies.physics_study.PhysicsRanges`: friction, payload,
    slope).
    """
    if runs < 1:
        raise ValueError(f'--runs = {runs}: need at least 1 run')
    base = config if config is not None else load_config()
    path_reference_from_config(load_waypoints(path_file), base)   # PathError before any run
    r = ranges or StudyRanges.for_config(base)
    rng = np.random.default_rng(seed)
    errors = np.column_stack([rng.uniform(-r.position_error, r.position_error, (runs, 2)),
                              rng.uniform(-r.heading_error, r.heading_error, runs)])
    noise = np.column_stack([rng.uniform(0.0, r.odom_noise_xy, runs),
                             rng.uniform(0.0, r.odom_noise_theta, runs)])
    classes: dict[str, np.ndarray] = {}
    if base_errors:
        if base.plant.model != 'velocity':
            raise ValueError('base_errors: needs a velocity base (plant.model: velocity)')
        classes = base_class_draws(rng, runs, r)
    physics: dict[str, np.ndarray] = {}
    if physics_errors:
        if base.plant.model != 'mujoco':
            raise ValueError('physics_errors: needs a MuJoCo plant (plant.model: mujoco)')
        physics = draw_physics(runs, seed, base, physics_ranges or PhysicsRanges())
    wall0 = time.monotonic()
    tasks = [(str(path_file), base, law, errors, noise, classes, physics) for law in laws]
    workers = max(1, min(jobs or len(laws), os.cpu_count() or 1, len(laws)))
    with Executor(scheduler, workers) as executor:
        rows = executor.map(_path_runs, tasks)
    settings = {'runs': runs, 'seed': seed, 'path': str(path_file), 'laws': list(laws),
                'dt_s': base.scenario.dt, 'plant_model': base.plant.model,
                'ranges': {'position_error': r.position_error,
                           'heading_error': r.heading_error,
                           'odom_noise_xy': r.odom_noise_xy,
                           'odom_noise_theta': r.odom_noise_theta},
                'base_errors': base_errors}
    if base_errors:
        settings['ranges'].update({k: getattr(r, k) for k in classes if k != 'omega_kinetic'},
                                  kinetic_share=r.kinetic_share)
    if physics_errors:
        settings['ranges'].update((physics_ranges or PhysicsRanges()).describe())
        settings['physics_errors'] = True
    return PathStudyResult(errors, noise, dict(zip(laws, rows)), settings,
                           time.monotonic() - wall0, classes)


__all__ = ['compare_path_laws', 'PATH_COMPARE_KEYS', 'path_compare_report',
           'PATH_SUCCESS_DEFINITION', 'PathStudyResult', 'run_path_study']
