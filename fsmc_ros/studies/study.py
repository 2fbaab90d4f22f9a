"""
Law comparison on one scenario and Monte-Carlo robustness study (``fsmc compare``, ``study``).

The study draws N scenarios from a seed (initial errors, disturbance amplitude, shape and
timing, mass and inertia mismatch, odometry noise; ranges in :class:`StudyRanges`) and runs
them for every law with the batch simulation of :mod:`fsmc_ros.core.batch`, in chunks of
runs (:mod:`fsmc_ros.studies.cluster`: local worker processes, or a Dask cluster). A run
succeeds when it converged before the disturbance and, after the disturbance, settled again
within ``recovery`` seconds of its end and stayed within the threshold to the end of the run
(:func:`run_success`). Computing returns result objects; files and figures are written by
separate functions that only consume them.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import time
from pathlib import Path
from typing import Any
from collections.abc import Sequence

import numpy as np

from fsmc_ros.core.batch import (batch_metrics, BatchSpec, ChannelArrays, prepare_metrics,
                                 SHAPES)
from fsmc_ros.core.config import apply_overrides, load_config
from fsmc_ros.core.metrics import DEFINITIONS
from fsmc_ros.core.params import Config, DisturbanceParams, LAWS
from fsmc_ros.core.progress import ProgressBar
from fsmc_ros.studies.cluster import chunks, Executor, report_progress, task_threads

STUDY_SHAPES = ('sine', 'step', 'noise')
# Metrics summarised per law (distributions, box plots).
SUMMARY_KEYS = ('convergence_time_before_s', 'convergence_time_after_s', 'mean_abs_xe',
                'mean_abs_ye', 'mean_abs_theta_e', 'max_position_error', 'max_abs_tau',
                'tv_rate_v_c', 'tv_rate_omega_c', 'tv_rate_tau', 'hf_share_tau',
                'max_abs_v_c', 'max_abs_omega_c', 'final_position_error',
                'final_true_position_error', 'steady_position_error')
COMPARE_KEYS = ('convergence_time_before_s', 'convergence_time_after_s', 'mean_abs_xe',
                'mean_abs_ye', 'mean_abs_theta_e', 'max_position_error', 'max_abs_tau',
                'control_effort', 'tv_rate_v_c', 'tv_rate_omega_c', 'tv_rate_tau',
                'hf_share_v_c', 'hf_share_omega_c', 'hf_share_tau', 'steady_position_error')


@dataclasses.dataclass(frozen=True)
class StudyRanges:
    """Ranges the study draws from, uniformly unless said otherwise."""

    position_error: float = 3.0          # [m] initial x and y offsets in [-r, r]
    heading_error: float = math.pi / 2   # [rad] initial heading offset in [-r, r]
    amplitude_scale: tuple[float, float] = (0.0, 2.0)  # x the config's channel amplitudes
    start: tuple[float, float] = (2.0, 6.0)    # [s] disturbance start
    length: tuple[float, float] = (0.5, 2.0)   # [s] disturbance duration
    frequency: tuple[float, float] = (0.5, 3.0)  # [rad/s] sine frequency
    mismatch: float = 0.5                # true m and I in nominal x [1 - r, 1 + r]
    odom_noise_xy: float = 0.005         # [m] std in [0, r]
    odom_noise_theta: float = 0.005      # [rad] std in [0, r]
    recovery: float = 1.0                # [s] allowed to settle after the disturbance
    # Velocity base only (plant.model: velocity):
    lag_scale: tuple[float, float] = (0.7, 1.3)    # x base.wheel_time_constant
    delay_scale: tuple[float, float] = (0.7, 1.3)  # x (delay_steps dt + delay)
    slip: float = 0.02                   # slip ratio of each wheel in [0, r]
    ticks_scale: tuple[float, float] = (0.5, 1.0)  # x base.encoder_ticks_per_rev
    # Velocity base with --base-errors classes: the base itself, drawn (the controller's
    # robot.* stays): the classes of issue 22 (doc/real_bases.md).
    base_errors: bool = False
    v_gain: tuple[float, float] = (0.8, 1.2)       # base.v_gain
    omega_gain: tuple[float, float] = (0.5, 1.2)   # base.omega_gain
    icr_offset: tuple[float, float] = (0.0, 0.15)  # [m] base.icr_offset
    omega_stiction: tuple[float, float] = (0.0, 0.1)  # [rad/s] base.omega_stiction
    v_bias: float = 0.05                 # [m/s] base.v_bias in [-r, r]
    omega_bias: float = 0.1              # [rad/s] base.omega_bias in [-r, r]
    omega_breakaway: tuple[float, float] = (0.0, 0.15)  # [rad/s] base.omega_breakaway
    kinetic_share: tuple[float, float] = (0.3, 1.0)  # base.omega_kinetic / omega_breakaway

    def describe(self) -> dict[str, Any]:
        """Return the ranges as a JSON-ready dict."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @classmethod
    def for_config(cls, config: Config) -> StudyRanges:
        """
        Return the ranges for a config: the defaults, or those of a velocity base.

        A velocity base is slow (v_max of the order of 1 m/s): initial errors up to 1 m and
        pi/4, the disturbance between 25 and 40 s of the run, and 10 s to settle after it.
        """
        if config.plant.model == 'mujoco' and not config.plant.commands_velocity:
            return cls(mismatch=0.0)   # the physics has its own mass: no mismatch to draw
        if not config.plant.commands_velocity:
            return cls()
        return cls(position_error=1.0, heading_error=math.pi / 4, start=(25.0, 40.0),
                   mismatch=0.0, recovery=10.0)


@dataclasses.dataclass
class StudySamples:
    """The drawn scenarios: the batch spec and the scalar draws for the CSV."""

    spec: BatchSpec
    columns: dict[str, np.ndarray]


def base_class_draws(rng: np.random.Generator, n: int,
                     ranges: StudyRanges) -> dict[str, np.ndarray]:
    """
    Draw n bases from the classes of ``ranges`` (base.* field name -> values).

    The stick-slip of the turn (breakaway, and the kinetic level as its share) is drawn
    after the others, so that those are what they were before it was a class.
    """
    out = dict(v_gain=rng.uniform(*ranges.v_gain, n),
               omega_gain=rng.uniform(*ranges.omega_gain, n),
               icr_offset=rng.uniform(*ranges.icr_offset, n),
               omega_stiction=rng.uniform(*ranges.omega_stiction, n),
               v_bias=rng.uniform(-ranges.v_bias, ranges.v_bias, n),
               omega_bias=rng.uniform(-ranges.omega_bias, ranges.omega_bias, n))
    out['omega_breakaway'] = rng.uniform(*ranges.omega_breakaway, n)
    out['omega_kinetic'] = out['omega_breakaway'] * rng.uniform(*ranges.kinetic_share, n)
    return out


def draw_samples(runs: int, seed: int, base: Config,
                 ranges: StudyRanges = StudyRanges()) -> StudySamples:
    """Draw ``runs`` scenarios reproducibly from ``seed`` (same seed, same samples)."""
    if runs < 1:
        raise ValueError(f'--runs = {runs}: need at least 1 run')
    rng = np.random.default_rng(seed)
    n = runs
    e_xy = rng.uniform(-ranges.position_error, ranges.position_error, (n, 2))
    e_th = rng.uniform(-ranges.heading_error, ranges.heading_error, n)
    mass = rng.uniform(1.0 - ranges.mismatch, 1.0 + ranges.mismatch, n)
    inertia = rng.uniform(1.0 - ranges.mismatch, 1.0 + ranges.mismatch, n)
    shape_idx = rng.integers(0, len(STUDY_SHAPES), n)
    scale = rng.uniform(*ranges.amplitude_scale, n)
    start = rng.uniform(*ranges.start, n)
    end = start + rng.uniform(*ranges.length, n)
    noise_xy = rng.uniform(0.0, ranges.odom_noise_xy, n)
    noise_th = rng.uniform(0.0, ranges.odom_noise_theta, n)
    noise_seed = rng.integers(0, 2 ** 31 - 1, n)
    shapes = np.array([SHAPES.index(STUDY_SHAPES[i]) for i in shape_idx])
    channels = {}
    for ch in DisturbanceParams.CHANNELS:
        cp = getattr(base.disturbance, ch)
        sign = np.where(rng.uniform(size=n) < 0.5, -1.0, 1.0)
        channels[ch] = ChannelArrays(
            shape=shapes, amplitude=sign * scale * cp.amplitude, start=start, end=end,
            frequency=rng.uniform(*ranges.frequency, n),
            phase=rng.uniform(-math.pi, math.pi, n),
            bandwidth=np.full(n, float(cp.bandwidth)),
            seed=rng.integers(0, 2 ** 31 - 1, n))
    columns = {'initial_error_x_m': e_xy[:, 0], 'initial_error_y_m': e_xy[:, 1],
               'initial_error_theta_rad': e_th, 'mass_scale': mass, 'inertia_scale': inertia,
               'disturbance_shape': np.array([STUDY_SHAPES[i] for i in shape_idx]),
               'disturbance_scale': scale, 'disturbance_start_s': start,
               'disturbance_end_s': end, 'odom_noise_xy_m': noise_xy,
               'odom_noise_theta_rad': noise_th}
    extra: dict[str, Any] = {}
    if base.plant.model == 'velocity':
        # Drawn after everything else, so a torque study draws what it always drew.
        b, dt = base.base, base.scenario.dt
        lag = b.wheel_time_constant * rng.uniform(*ranges.lag_scale, n)
        delay = (b.delay_steps * dt + b.delay) * rng.uniform(*ranges.delay_scale, n)
        slip_r = rng.uniform(0.0, ranges.slip, n)
        slip_l = rng.uniform(0.0, ranges.slip, n)
        ticks = np.round(b.encoder_ticks_per_rev * rng.uniform(*ranges.ticks_scale, n))
        extra = dict(wheel_time_constant=lag, delay_steps=np.zeros(n, np.int64),
                     delay=np.minimum(delay, 1.0), slip_right=slip_r, slip_left=slip_l,
                     encoder_ticks_per_rev=ticks.astype(np.int64))
        columns.update(wheel_time_constant_s=lag, delay_s=extra['delay'], slip_right=slip_r,
                       slip_left=slip_l, encoder_ticks_per_rev=extra['encoder_ticks_per_rev'])
        if ranges.base_errors:
            # Drawn last again: a study without base errors draws what it always drew.
            skid = base_class_draws(rng, n, ranges)
            extra.update(skid)
            columns.update({f'base_{k}': v for k, v in skid.items()})
    spec = BatchSpec(initial_error=np.column_stack([e_xy, e_th]), mass_scale=mass,
                     inertia_scale=inertia, odom_noise_xy=noise_xy, odom_noise_theta=noise_th,
                     noise_seed=noise_seed, disturbance=channels, **extra)
    return StudySamples(spec, columns)


def run_success(metrics: dict[str, Any], window: tuple[float, float],
                recovery: float) -> bool:
    """Converged before the disturbance, settled by its end + ``recovery`` and stayed."""
    before = metrics['convergence_time_before_s']
    after = metrics['convergence_time_after_s']
    if before is None:
        return False
    if not math.isfinite(window[0]):
        return True
    return after is not None and after <= window[1] + recovery


def slice_spec(spec: BatchSpec, part: slice) -> BatchSpec:
    """Return the runs ``part`` of a batch spec (every per-run array sliced alike)."""
    return spec.subset(part.start, part.stop)


def _run_chunk(task: tuple[Config, BatchSpec, list[str]]) -> dict[str, list[dict[str, Any]]]:
    """Per law, the metrics of one chunk of runs (a task of :class:`cluster.Executor`)."""
    base, spec, laws = task
    # Every core when run here; one thread in a worker (the workers spread over the cores).
    return batch_metrics(base, spec, laws,
                         progress=lambda k, n: report_progress(k / max(n, 1)),
                         threads=task_threads())


def study_tasks(base: Config, spec: BatchSpec, laws: Sequence[str]
                ) -> list[tuple[Config, BatchSpec, list[str]]]:
    """
    One task per chunk of :data:`cluster.CHUNK_RUNS` runs, with every law.

    A chunk's odometry noise is drawn once and its disturbance evaluated once for all its
    laws, which run together run by run (:func:`core.batch.batch_metrics`); the chunks do
    not depend on where they run.
    """
    return [(base, slice_spec(spec, part), list(laws)) for part in chunks(spec.size)]


@dataclasses.dataclass
class StudyResult:
    """Per-law metrics and success of every run, with the samples that produced them."""

    samples: StudySamples
    metrics: dict[str, list[dict[str, Any]]]
    success: dict[str, np.ndarray]
    settings: dict[str, Any]
    wall_s: float

    def summary(self) -> dict[str, Any]:
        """Success rates and metric distributions per law (JSON-ready)."""
        laws: dict[str, Any] = {}
        for law, rows in self.metrics.items():
            ok = self.success[law]
            dist: dict[str, Any] = {}
            for key in SUMMARY_KEYS:
                values = np.array([r[key] for r in rows if r.get(key) is not None], float)
                dist[key] = _distribution(values, len(rows))
            laws[law] = {'runs': len(rows), 'successes': int(ok.sum()),
                         'success_rate': float(ok.mean()), 'metrics': dist}
        return {'settings': self.settings, 'laws': laws, 'wall_s': self.wall_s,
                'definitions': {'success': SUCCESS_DEFINITION,
                                **{k: DEFINITIONS[k] for k in SUMMARY_KEYS}}}


SUCCESS_DEFINITION = (
    'converged (|(x_e, y_e)| below the threshold from some time before the disturbance start '
    'up to it) and, after the disturbance, below the threshold again from at most recovery '
    'seconds after the disturbance end to the end of the run')


def _distribution(values: np.ndarray, runs: int) -> dict[str, Any]:
    if len(values) == 0:
        return {'defined': 0, 'of': runs}
    q = np.percentile(values, [0, 5, 50, 95, 100])
    return {'defined': int(len(values)), 'of': runs, 'mean': float(np.mean(values)),
            'min': float(q[0]), 'p5': float(q[1]), 'median': float(q[2]),
            'p95': float(q[3]), 'max': float(q[4])}


def study_setup(config: Config | None, laws: Sequence[str], duration: float | None,
                dt: float | None, trajectory: str, reference: str,
                ranges: StudyRanges | None, base_errors: bool = False,
                physics_errors: bool = False) -> tuple[Config, StudyRanges]:
    """
    Return the base config of a study's runs and its ranges (see :func:`run_study`).

    Refuse unknown laws and errors the plant model cannot have (ValueError).
    """
    for law in laws:
        if law not in LAWS:
            raise ValueError(f'unknown law {law!r}; known: {", ".join(LAWS)}')
    if not laws:
        raise ValueError('--laws: name at least one law')
    config = config if config is not None else load_config()
    velocity = config.plant.commands_velocity
    if physics_errors and config.plant.model != 'mujoco':
        raise ValueError('--base-errors physics: needs a MuJoCo plant (plant.model: mujoco)')
    if duration is None:
        duration = config.scenario.duration if velocity else 10.0
    if dt is None:
        dt = config.scenario.dt if velocity else 0.001
    if ranges is None:
        ranges = StudyRanges.for_config(config)
    if base_errors:
        if config.plant.model != 'velocity':
            raise ValueError('--base-errors: needs a velocity base (plant.model: velocity)')
        ranges = dataclasses.replace(ranges, base_errors=True)
    base = config.with_values(
        scenario__duration=duration, scenario__dt=dt, scenario__trajectory=trajectory,
        scenario__reference=reference)
    return base, ranges


def run_study(runs: int = 500, seed: int = 0, duration: float | None = None,
              dt: float | None = None, laws: Sequence[str] = LAWS,
              config: Config | None = None, trajectory: str = 'sine',
              reference: str = 'consistent', ranges: StudyRanges | None = None,
              jobs: int | None = None, progress: bool = True,
              scheduler: str | None = None, base_errors: bool = False) -> StudyResult:
    """
    Run the Monte-Carlo study for every law; reproducible from ``seed``.

    ``duration`` and ``dt`` default to 10 s at 1 ms for the torque robot and to the
    config's own for a velocity base (its odometry rate); ``ranges`` to
    :meth:`StudyRanges.for_config`. The runs go in chunks of :data:`cluster.CHUNK_RUNS` per
    law to ``jobs`` local processes (default: the CPU count) or, with ``scheduler``
    (``tcp://HOST:PORT``), to a Dask cluster: the same chunks, so the same numbers.
    ``base_errors`` (a velocity base) also draws the base's own classes
    (:class:`StudyRanges`: v_gain .. omega_bias) for every run. A MuJoCo config runs on
    physics: :func:`fsmc_ros.studies.physics_study.run_physics_study`.
    """
    base, ranges = study_setup(config, laws, duration, dt, trajectory, reference, ranges,
                               base_errors)
    velocity = base.plant.commands_velocity
    if base.plant.model == 'mujoco':
        raise ValueError('a MuJoCo config is studied by studies.physics_study.'
                         'run_physics_study')
    samples = draw_samples(runs, seed, base, ranges)
    laws = list(laws)
    t0 = time.perf_counter()
    tasks = study_tasks(base, samples.spec, laws)
    jobs = min(len(tasks), os.cpu_count() or 1) if jobs is None else max(1, jobs)
    bar = ProgressBar(len(tasks), f'study {runs} runs x {len(laws)} laws') \
        if progress else None
    with Executor(scheduler, jobs) as executor:
        where = executor.where(len(tasks))
        if where != 'dask':
            # Compile (or load) the kernels here, once, before the workers fork: they
            # inherit them (a Dask worker compiles into its own machine's cache).
            prepare_metrics(base, samples.spec, laws,
                            threads=None if where == 'here' else 1)
        outputs = executor.map(_run_chunk, tasks, bar.callback if bar is not None else None)
    if bar is not None:
        bar.update(len(tasks))
        bar.close()
    wall = time.perf_counter() - t0
    windows = samples.spec.windows(DisturbanceParams.KINEMATIC if velocity
                                   else DisturbanceParams.CHANNELS)
    metrics = {law: [m for out in outputs for m in out[law]] for law in laws}
    success = {law: np.array([run_success(m, w, ranges.recovery)
                              for m, w in zip(rows, windows)]) for law, rows in metrics.items()}
    # the duration and step that ran (a velocity base's come from its config when None)
    settings = {'runs': runs, 'seed': seed, 'duration_s': base.scenario.duration,
                'dt_s': base.scenario.dt,
                'plant_model': base.plant.model,
                'trajectory': trajectory, 'reference': reference, 'laws': laws,
                'threshold_m': base.scenario.threshold, 'ranges': ranges.describe()}
    return StudyResult(samples, metrics, success, settings, wall)


def write_study(result: StudyResult, out: Path) -> list[Path]:
    """Write runs.csv, summary.json, boxplots.png and success_map.png into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    cols = result.samples.columns
    keys = [k for k in DEFINITIONS if any(k in r for rows in result.metrics.values()
                                          for r in rows[:1])]
    csv_path = out / 'runs.csv'
    with open(csv_path, 'w', newline='', encoding='utf-8') as f:
        w = csv.writer(f)
        w.writerow(['law', 'run', *cols, 'success', *keys])
        for law, rows in result.metrics.items():
            for i, r in enumerate(rows):
                w.writerow([law, i, *(_cell(cols[c][i]) for c in cols),
                            int(result.success[law][i]), *(_cell(r.get(k)) for k in keys)])
    json_path = out / 'summary.json'
    json_path.write_text(json.dumps(result.summary(), indent=2, sort_keys=True) + '\n',
                         encoding='utf-8')
    return [csv_path, json_path, *plot_study(result, out)]


def _cell(v: Any) -> Any:
    if v is None:
        return ''
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    return v.item() if isinstance(v, np.generic) else v


def _pyplot() -> Any:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def plot_study(result: StudyResult, out: Path) -> list[Path]:
    """Box plots of the metrics per law and a success map; return the PNG paths."""
    plt = _pyplot()
    laws = list(result.metrics)
    panels = (('mean_abs_xe', 'mean |x_e| [m]', False), ('mean_abs_ye', 'mean |y_e| [m]', False),
              ('mean_abs_theta_e', 'mean |theta_e| [rad]', False),
              ('tv_rate_tau', 'TV(tau)/s [N m/s]', True))
    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 4))
    for ax, (key, label, log) in zip(axes, panels):
        data = [[r[key] for r in result.metrics[law] if r.get(key) is not None] or [np.nan]
                for law in laws]
        ax.boxplot(data)
        ax.set_xticks(range(1, len(laws) + 1), laws, rotation=20)
        ax.set_title(label)
        if log:
            ax.set_yscale('log')
        else:
            ax.set_yscale('symlog', linthresh=1e-3)
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"fsmc study: {result.settings['runs']} runs, seed {result.settings['seed']}")
    fig.tight_layout()
    box = out / 'boxplots.png'
    fig.savefig(box, dpi=100)
    plt.close(fig)
    cols = result.samples.columns
    dist0 = np.hypot(cols['initial_error_x_m'], cols['initial_error_y_m'])
    fig, axes = plt.subplots(2, len(laws), figsize=(3.6 * len(laws), 7), squeeze=False)
    for j, law in enumerate(laws):
        ok = result.success[law]
        for row, (xs, ys, xl, yl) in enumerate((
                (dist0, cols['initial_error_theta_rad'], 'initial |(x, y)| error [m]',
                 'initial heading error [rad]'),
                (cols['mass_scale'], cols['disturbance_scale'], 'true / nominal mass',
                 'disturbance amplitude scale'))):
            ax = axes[row][j]
            ax.scatter(xs[ok], ys[ok], s=6, c='tab:green', label='success')
            ax.scatter(xs[~ok], ys[~ok], s=10, c='tab:red', marker='x', label='failure')
            ax.set_xlabel(xl)
            ax.set_ylabel(yl)
            if row == 0:
                ax.set_title(f'{law}: {100 * ok.mean():.1f} % success')
    axes[0][0].legend(loc='upper right', fontsize=7)
    fig.tight_layout()
    smap = out / 'success_map.png'
    fig.savefig(smap, dpi=100)
    plt.close(fig)
    return [box, smap]


def compare_laws(trajectory: str, config: Config | None = None,
                 reference: str = 'consistent', laws: Sequence[str] = LAWS) -> dict[str, Any]:
    """
    Simulate one scenario with every law; the paper's initial error on its trajectories.

    ``config`` is the base (default config/paper.yaml; with ``fsmc compare``: --config and
    -p); the trajectory, reference form and law are set over it.
    """
    from fsmc_ros.physics.simulation import simulate
    base = config if config is not None else load_config()
    # scenario.initial_error: auto (the default) is the paper's for its trajectories.
    overrides: dict[str, Any] = {'scenario.trajectory': trajectory,
                                 'scenario.reference': reference}
    return {law: simulate(apply_overrides(base, dict(overrides, **{'kinematic.law': law}),
                                          'compare'))
            for law in laws}


def compare_report(trajectory: str, results: dict[str, Any]) -> dict[str, Any]:
    """Metrics per law and the check of ``coupled`` against a third of Table 1."""
    from fsmc_ros.core.paper import PAPER_TABLE1
    metrics = {law: r.metrics() for law, r in results.items()}
    ref_name = trajectory if trajectory in PAPER_TABLE1 else 'circle'
    paper = PAPER_TABLE1[ref_name]
    bound = {'mean_abs_xe': paper[2] / 3.0, 'mean_abs_ye': paper[3] / 3.0}
    first = next(iter(results.values()))
    report: dict[str, Any] = {
        'trajectory': trajectory, 'reference': first.reference,
        'laws': metrics,
        'table1': {'of': ref_name, 'mean_abs_xe': paper[2], 'mean_abs_ye': paper[3]},
        'third_of_table1': bound}
    tau = {law: m.get('tv_rate_tau') for law, m in metrics.items()}
    checks: dict[str, Any] = {}
    if 'coupled' in metrics:
        m = metrics['coupled']
        checks['coupled_converged'] = m['convergence_time_before_s'] is not None
        checks['coupled_within_third_of_table1'] = (m['mean_abs_xe'] <= bound['mean_abs_xe']
                                                    and m['mean_abs_ye'] <= bound['mean_abs_ye'])
    if tau.get('smc_sign'):
        for law in ('paper', 'coupled'):
            if tau.get(law) is not None:
                checks[f'tv_tau_{law}_over_smc_sign'] = tau[law] / tau['smc_sign']
    report['checks'] = checks
    return report


def plot_compare(results: dict[str, Any], out: Path) -> list[Path]:
    """Overlaid figures of every law: path, errors, commands, torques; return the PNGs."""
    plt = _pyplot()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    first = next(iter(results.values()))
    name = first.trajectory
    paths = []
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(first['x_r'], first['y_r'], 'k--', lw=1.5, label='reference')
    for law, r in results.items():
        ax.plot(r['x'], r['y'], lw=1, label=law)
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.legend(fontsize=8)
    ax.set_title(f'{name} ({first.reference} reference): paths')
    paths.append(out / f'compare_{name}_path.png')
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    for tag, signals in (('errors', (('x_e', 'x_e [m]'), ('y_e', 'y_e [m]'),
                                     ('theta_e', 'theta_e [rad]'))),
                         ('commands', (('v_c', 'v_c [m/s]'), ('omega_c', 'omega_c [rad/s]'))),
                         ('torques', (('tau_r', 'tau_r [N m]'), ('tau_l', 'tau_l [N m]')))):
        fig, axes = plt.subplots(len(signals), 1, figsize=(9, 2.6 * len(signals)),
                                 sharex=True)
        for ax, (sig_name, label) in zip(axes, signals):
            for law, r in results.items():
                ax.plot(r['t'], r[sig_name], lw=0.8, label=law)
            ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
            if tag == 'torques':
                ax.set_yscale('symlog', linthresh=1.0)
        axes[0].legend(fontsize=8, ncol=len(results))
        axes[-1].set_xlabel('t [s]')
        fig.suptitle(f'{name} ({first.reference} reference): {tag}')
        fig.tight_layout()
        paths.append(out / f'compare_{name}_{tag}.png')
        fig.savefig(paths[-1], dpi=100)
        plt.close(fig)
    return paths
