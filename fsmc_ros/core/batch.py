"""
Batch closed loop: N runs of one scenario through the compiled kernel, over threads.

The runs share the trajectory, the gains (and so the law), the step and the duration; each
run has its own initial error, disturbance channels (shape, amplitude, timing, frequency,
phase, noise seed), true mass and inertia, odometry noise, and the velocity base's lag,
delay, slip and encoders. Each run is the compiled loop of
:func:`fsmc_ros.core.simulation.simulate` (:mod:`fsmc_ros.core.kernel`): run i of a batch
equals the single simulation of the same parameters bit for bit (the tests hold it).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import time
from typing import Any
from collections.abc import Callable, Iterable, Sequence

import numpy as np

from fsmc_ros.core.base import base_coefficients, COEFFICIENTS, delay_substeps, SKID_FIELDS
from fsmc_ros.core.config import flatten
from fsmc_ros.core.disturbance import (AMPLITUDE, END, FREQUENCY, NOISE_COMPONENTS, NOISE_GAIN,
                                       PHASE, SHAPE, SHAPES, START)
from fsmc_ros.core.fuzzy import FuzzyGain
from fsmc_ros.core.params import ChannelParams, Config, DisturbanceParams
from fsmc_ros.core.simulation import metric_series, run_frame, SIGNALS, TRUTH_SIGNALS
from fsmc_ros.core.trajectory import resolve_initial_error, TimeScale, Trajectory

# Signals the metrics need; the default record of a batch.
METRIC_SIGNALS = ('x_e', 'y_e', 'theta_e', 'v_c', 'omega_c', 'tau_r', 'tau_l')
# What the velocity model adds: the true pose and the reference (steady_position_error).
TRUTH_METRIC_SIGNALS = ('x_r', 'y_r', 'x_true', 'y_true')
# The turn's stick-slip (base.py: F), drawn per run as a class of --base-errors classes.
STICK_SLIP_FIELDS = ('omega_breakaway', 'omega_kinetic')
# Flat parameter names that may differ between the runs of one batch.
PER_RUN_KEYS = ('scenario.initial_error', 'plant.mass_scale', 'plant.inertia_scale',
                'plant.odom_noise_xy', 'plant.odom_noise_theta', 'plant.noise_seed',
                'base.wheel_time_constant', 'base.delay_steps', 'base.delay',
                'base.slip_right', 'base.slip_left', 'base.encoder_ticks_per_rev',
                *(f'base.{name}' for name in SKID_FIELDS),
                *(f'base.{name}' for name in STICK_SLIP_FIELDS))
# BatchSpec fields of the velocity base (None: the shared config's value for every run).
BASE_FIELDS = ('wheel_time_constant', 'delay_steps', 'delay', 'slip_right', 'slip_left',
               'encoder_ticks_per_rev', *SKID_FIELDS, *STICK_SLIP_FIELDS)
BLOCK = 64  # runs per call of the kernel (their odometry noise is drawn at once)


@dataclasses.dataclass(frozen=True)
class ChannelArrays:
    """One disturbance channel with one entry per run (fields of ``ChannelParams``)."""

    shape: np.ndarray      # index into SHAPES
    amplitude: np.ndarray  # channel unit
    start: np.ndarray      # [s]
    end: np.ndarray        # [s]
    frequency: np.ndarray  # [rad/s]
    phase: np.ndarray      # [rad]
    bandwidth: np.ndarray  # [Hz]
    seed: np.ndarray       # noise seed

    @classmethod
    def from_params(cls, channels: Sequence[ChannelParams]) -> ChannelArrays:
        """Stack the channels of N runs."""
        def col(name: str, dtype: Any = float) -> np.ndarray:
            return np.array([getattr(c, name) for c in channels], dtype=dtype)
        return cls(np.array([SHAPES.index(c.shape) for c in channels]), col('amplitude'),
                   col('start'), col('end'), col('frequency'), col('phase'), col('bandwidth'),
                   col('seed', np.int64))

    def active(self) -> np.ndarray:
        """Return where the channel is not zero (a shape other than none and A != 0)."""
        return (self.shape != 0) & (self.amplitude != 0.0)


@dataclasses.dataclass(frozen=True)
class BatchSpec:
    """What differs between the N runs of a batch (arrays of one entry per run)."""

    initial_error: np.ndarray      # (N, 3): x [m], y [m], theta [rad], world frame
    mass_scale: np.ndarray         # true mass / nominal mass
    inertia_scale: np.ndarray      # true inertia / nominal inertia
    odom_noise_xy: np.ndarray      # [m] std of the position noise
    odom_noise_theta: np.ndarray   # [rad] std of the heading noise
    noise_seed: np.ndarray         # seed of the odometry noise
    disturbance: dict[str, ChannelArrays]  # keyed by DisturbanceParams.CHANNELS
    # Velocity base (plant.model: velocity), None for the shared config's value:
    wheel_time_constant: np.ndarray | None = None  # [s]
    delay_steps: np.ndarray | None = None           # whole control steps
    delay: np.ndarray | None = None                 # [s]
    slip_right: np.ndarray | None = None            # slip ratio
    slip_left: np.ndarray | None = None             # slip ratio
    encoder_ticks_per_rev: np.ndarray | None = None  # 0: exact angles
    v_gain: np.ndarray | None = None          # ground speed / commanded
    omega_gain: np.ndarray | None = None      # turn rate / commanded
    icr_offset: np.ndarray | None = None      # [m] centre of rotation ahead of the axle
    omega_stiction: np.ndarray | None = None  # [rad/s] turn deadband
    v_bias: np.ndarray | None = None          # [m/s]
    omega_bias: np.ndarray | None = None      # [rad/s]
    omega_breakaway: np.ndarray | None = None  # [rad/s] the turn breaks loose above it
    omega_kinetic: np.ndarray | None = None    # [rad/s] and sticks again below it

    @property
    def size(self) -> int:
        """Return the number of runs N."""
        return int(len(self.mass_scale))

    def subset(self, lo: int, hi: int) -> BatchSpec:
        """Return runs lo..hi-1 as a spec of their own (run j is run lo + j here)."""
        cut = {f.name: getattr(self, f.name)[lo:hi] for f in dataclasses.fields(self)
               if f.name != 'disturbance' and getattr(self, f.name) is not None}
        channels = {ch: ChannelArrays(*(getattr(arr, f.name)[lo:hi]
                                        for f in dataclasses.fields(arr)))
                    for ch, arr in self.disturbance.items()}
        return dataclasses.replace(self, disturbance=channels, **cut)

    def run_config(self, base: Config, i: int) -> Config:
        """Return the single-run Config of run i (base plus the per-run values)."""
        err: Any = [float(v) for v in self.initial_error[i]]
        sc = base.scenario
        paper = resolve_initial_error(sc.trajectory, 'auto')
        if sc.initial_error == 'auto' and tuple(err) == paper:
            err = 'auto'
        dotted: dict[str, Any] = {
            'scenario.initial_error': err,
            'plant.mass_scale': float(self.mass_scale[i]),
            'plant.inertia_scale': float(self.inertia_scale[i]),
            'plant.odom_noise_xy': float(self.odom_noise_xy[i]),
            'plant.odom_noise_theta': float(self.odom_noise_theta[i]),
            'plant.noise_seed': int(self.noise_seed[i])}
        for name in BASE_FIELDS:
            arr = getattr(self, name)
            if arr is not None:
                integer = name in ('delay_steps', 'encoder_ticks_per_rev')
                dotted[f'base.{name}'] = int(arr[i]) if integer else float(arr[i])
        for ch, arr in self.disturbance.items():
            for f in dataclasses.fields(arr):
                value = getattr(arr, f.name)[i]
                if f.name == 'shape':
                    value = SHAPES[int(value)]
                elif f.name == 'seed':
                    value = int(value)
                else:
                    value = float(value)
                dotted[f'disturbance.{ch}.{f.name}'] = value
        return base.with_values(**dotted)

    def windows(self, channels: Sequence[str] = DisturbanceParams.CHANNELS
                ) -> list[tuple[float, float]]:
        """Per run, (start, end) [s] of the active disturbance, as DisturbanceParams.window."""
        starts = np.full(self.size, math.inf)
        ends = np.full(self.size, -math.inf)
        any_on = np.zeros(self.size, dtype=bool)
        for name, ch in self.disturbance.items():
            if name not in channels:
                continue
            on = ch.active()
            starts = np.where(on, np.minimum(starts, ch.start), starts)
            ends = np.where(on, np.maximum(ends, ch.end), ends)
            any_on |= on
        return [(float(s), float(e)) if a else (math.inf, math.inf)
                for s, e, a in zip(starts, ends, any_on)]


def spec_from_configs(configs: Sequence[Config]) -> tuple[Config, BatchSpec]:
    """
    Split N configs into the shared part (the first config) and the per-run arrays.

    Raise ``ValueError`` if the configs differ in anything but :data:`PER_RUN_KEYS` and the
    disturbance channels.
    """
    if not configs:
        raise ValueError('a batch needs at least one run')
    base = configs[0]
    shared = {k: v for k, v in flatten(base).items()
              if k not in PER_RUN_KEYS and not k.startswith('disturbance.')}
    for i, c in enumerate(configs[1:], 1):
        for k, v in flatten(c).items():
            if k in shared and shared[k] != v:
                raise ValueError(f'run {i}: {k} = {v!r} differs from run 0 ({shared[k]!r}); '
                                 'only initial errors, plant mismatch, odometry noise and '
                                 'disturbances may differ in a batch')
    plants = [c.plant for c in configs]
    bases = [c.base for c in configs]
    base_arrays = {name: np.array([getattr(b, name) for b in bases],
                                  dtype=np.int64 if name in ('delay_steps',
                                                             'encoder_ticks_per_rev')
                                  else float)
                   for name in BASE_FIELDS}
    spec = BatchSpec(
        initial_error=np.array([resolve_initial_error(c.scenario.trajectory,
                                                      c.scenario.initial_error)
                                for c in configs], dtype=float),
        mass_scale=np.array([p.mass_scale for p in plants], dtype=float),
        inertia_scale=np.array([p.inertia_scale for p in plants], dtype=float),
        odom_noise_xy=np.array([p.odom_noise_xy for p in plants], dtype=float),
        odom_noise_theta=np.array([p.odom_noise_theta for p in plants], dtype=float),
        noise_seed=np.array([p.noise_seed for p in plants], dtype=np.int64),
        disturbance={ch: ChannelArrays.from_params([getattr(c.disturbance, ch)
                                                    for c in configs])
                     for ch in DisturbanceParams.CHANNELS},
        **base_arrays)
    return base, spec


def disturbance_tables(spec: BatchSpec) -> tuple[np.ndarray, ...]:
    """
    Per run, the arguments of :func:`fsmc_ros.core.disturbance.disturbance_value`.

    (table (N, 4, 7), omegas (N, 4, 32), phases (N, 4, 32), start (N,), end (N,)): the rows
    that :class:`fsmc_ros.core.disturbance.Disturbance` builds from each run's channels, with
    the same noise draws (uniform frequencies, then phases, from the channel's seed).
    """
    size = spec.size
    table = np.zeros((size, 4, 7))
    omegas = np.zeros((size, 4, NOISE_COMPONENTS))
    phases = np.zeros((size, 4, NOISE_COMPONENTS))
    start = np.full(size, math.inf)
    end = np.full(size, -math.inf)
    for c, ch in enumerate(DisturbanceParams.CHANNELS):
        arr = spec.disturbance[ch]
        on = arr.active()
        table[:, c, SHAPE] = np.where(on, arr.shape, 0)
        table[:, c, AMPLITUDE] = arr.amplitude
        table[:, c, START] = arr.start
        table[:, c, END] = arr.end
        table[:, c, FREQUENCY] = arr.frequency
        table[:, c, PHASE] = arr.phase
        start = np.where(on, np.minimum(start, arr.start), start)
        end = np.where(on, np.maximum(end, arr.end), end)
        for i in np.flatnonzero(on & (arr.shape == SHAPES.index('noise'))):
            rng = np.random.default_rng(int(arr.seed[i]))
            freqs = rng.uniform(0.0, arr.bandwidth[i], NOISE_COMPONENTS)
            omegas[i, c] = [2.0 * math.pi * float(f) for f in freqs]
            phases[i, c] = rng.uniform(0.0, 2.0 * math.pi, NOISE_COMPONENTS)
            table[i, c, NOISE_GAIN] = float(arr.amplitude[i]) * math.sqrt(
                2.0 / NOISE_COMPONENTS)
    return table, omegas, phases, start, end


def base_tables(config: Config, spec: BatchSpec) -> np.ndarray:
    """Per run, the velocity base's coefficients (base.base_coefficients), N x COEFFICIENTS."""
    b, size, dt = config.base, spec.size, config.scenario.dt
    if config.plant.model != 'velocity':
        return np.zeros((size, len(COEFFICIENTS)))

    def per_run(name: str) -> np.ndarray:
        arr = getattr(spec, name)
        return np.full(size, getattr(b, name)) if arr is None else np.asarray(arr)

    cols = [per_run(name) for name in BASE_FIELDS]
    drawn = SKID_FIELDS.keys() | set(STICK_SLIP_FIELDS)
    classes = {name: per_run(name) for name in drawn}
    varied = any(getattr(spec, name) is not None for name in drawn)
    rows = []
    for i, (tc, k, d, s_r, s_l, ticks) in enumerate(zip(*cols[:6])):
        run_base = b if not varied else dataclasses.replace(
            b, **{name: float(col[i]) for name, col in classes.items()})
        delay = delay_substeps(dataclasses.replace(b, delay_steps=int(k), delay=float(d)),
                               config.plant, dt)
        rows.append(base_coefficients(run_base, config.plant, dt, float(tc), delay,
                                      float(s_r), float(s_l), float(ticks)))
    return np.array(rows, dtype=float).reshape(size, len(COEFFICIENTS))


@dataclasses.dataclass
class BatchResult:
    """Recorded signals of N runs: ``data[name]`` is (steps + 1, N), ``data['t']`` 1-D."""

    data: dict[str, np.ndarray]
    config: Config
    spec: BatchSpec
    trajectory: str
    reference: str
    time_scale: TimeScale = TimeScale(1.0, '', False)

    @property
    def size(self) -> int:
        """Return the number of runs N."""
        return self.spec.size

    def run(self, i: int) -> dict[str, np.ndarray]:
        """Return the recorded series of run i as 1-D arrays (the layout of SimResult.data)."""
        return {k: (v if v.ndim == 1 else v[:, i]) for k, v in self.data.items()}

    def metrics(self, threshold: float | None = None,
                chatter_cutoff_hz: float | None = None,
                spectral: bool = True) -> list[dict[str, Any]]:
        """Metrics of every run (:func:`fsmc_ros.core.metrics.compute_metrics`)."""
        return _run_metrics(self.data, self.config, self.windows(), threshold,
                            chatter_cutoff_hz, spectral)

    def windows(self) -> list[tuple[float, float]]:
        """Per run, the disturbance window the plant model feels (see disturbance_window)."""
        return _windows(self.config, self.spec)


def _windows(config: Config, spec: BatchSpec) -> list[tuple[float, float]]:
    if config.plant.model == 'velocity':
        return spec.windows(DisturbanceParams.KINEMATIC)
    return spec.windows()


def _run_metrics(data: dict[str, np.ndarray], config: Config,
                 windows: Sequence[tuple[float, float]], threshold: float | None,
                 chatter_cutoff_hz: float | None, spectral: bool = True
                 ) -> list[dict[str, Any]]:
    """Metrics of the runs recorded in ``data`` (the layout of BatchResult.data)."""
    from fsmc_ros.core.metrics import CHATTER_FREQUENCY_HZ, compute_metrics_rows
    thr = config.scenario.threshold if threshold is None else threshold
    fc = CHATTER_FREQUENCY_HZ if chatter_cutoff_hz is None else chatter_cutoff_hz
    rows = {k: (v if v.ndim == 1 else v.T) for k, v in metric_series(data, config).items()}
    return compute_metrics_rows(rows, windows, thr, fc, spectral)


@dataclasses.dataclass
class _Inputs:
    """The kernel's arguments of a batch that do not depend on the law, per run or shared."""

    config: Config
    spec: BatchSpec
    traj: Trajectory
    scale: TimeScale
    order: list[str]      # recorded signals but t
    select: np.ndarray    # their indices in the kernel's row
    times: np.ndarray     # [s]
    refs: np.ndarray      # (5, n + 1) reference
    x0: np.ndarray        # (N, 3) initial pose
    mass: np.ndarray      # [kg] true mass per run
    inertia: np.ndarray   # [kg m^2] true inertia per run
    disturbance: tuple[np.ndarray, ...]  # disturbance_tables(spec)
    coef: np.ndarray      # base_tables(config, spec)
    noise_on: np.ndarray  # odometry noise on, per run
    n: int                # steps
    dt: float             # [s]
    noise: np.ndarray | None = None  # every run's odometry noise (batch_inputs), or None


# What batch_inputs keeps of the odometry noise at most [bytes]; more is drawn per block.
NOISE_KEEP_BYTES = 64 * 2 ** 20


def batch_inputs(config: Config, spec: BatchSpec, record: Iterable[str] = SIGNALS,
                 trajectory: Trajectory | None = None) -> _Inputs:
    """
    Return the kernel's inputs of a batch that do not depend on the law's gains, for re-use.

    The reference, the disturbance and base tables, and the runs' odometry noise (when it
    takes at most :data:`NOISE_KEEP_BYTES`): what every ``simulate_batch(config', spec,
    record=record, inputs=...)`` of configs that differ from ``config`` in ``kinematic.*``
    alone would compute again (a tuning's candidates). The caller keeps the match.
    """
    inp = _inputs(config, spec, trajectory, record)
    if inp.noise_on.any() and spec.size * (inp.n + 1) * 3 * 8 <= NOISE_KEEP_BYTES:
        inp.noise = _odometry_noise(inp, 0, spec.size)
    return inp


def _inputs(config: Config, spec: BatchSpec, trajectory: Trajectory | None,
            record: Iterable[str]) -> _Inputs:
    velocity = config.plant.model == 'velocity'
    known = SIGNALS + TRUTH_SIGNALS if velocity else SIGNALS
    names = set(record) | {'t'}
    unknown = names - set(known)
    if unknown:
        raise ValueError(f'unknown signals to record: {", ".join(sorted(unknown))}')
    traj, scale, dt, n = run_frame(config, trajectory)
    size = spec.size
    ref0 = traj.evaluate(0.0)
    err = spec.initial_error
    x0 = np.column_stack([ref0.x_r - err[:, 0], ref0.y_r - err[:, 1],
                          ref0.theta_r - err[:, 2]]).reshape(size, 3)
    times = np.arange(n + 1) * dt
    refs = np.array(traj.evaluate(times)[:5], dtype=float)
    order = [s for s in known if s in names and s != 't']
    select = np.array([known.index(s) for s in order], dtype=np.int64)
    return _Inputs(config, spec, traj, scale, order, select, times, refs, x0,
                   config.robot.mass * spec.mass_scale,
                   config.robot.inertia * spec.inertia_scale, disturbance_tables(spec),
                   base_tables(config, spec),
                   (spec.odom_noise_xy > 0.0) | (spec.odom_noise_theta > 0.0), n, dt)


def _runner(size: int, threads: int | None) -> tuple[Any, int]:
    """(kernel function, runs per call): over threads unless ``threads`` is 1."""
    from fsmc_ros.core import kernel
    if (threads is None or threads > 1) and size > 1:
        used = kernel.set_threads(threads or os.cpu_count() or 1)
        if used > 1:
            return kernel.run_parallel, BLOCK * used
    return kernel.run_serial, BLOCK


def _odometry_noise(inp: _Inputs, lo: int, hi: int,
                    buffer: np.ndarray | None = None) -> np.ndarray:
    """
    Return the standard normal draws of runs lo..hi-1, (runs, n + 1 or 0, 3).

    ``buffer`` (at least hi - lo, n + 1, 3), if given, receives them (no new pages per
    block); its rows of runs without odometry noise are left as they are, unread by the
    kernel.
    """
    on = inp.noise_on[lo:hi]
    if not on.any():
        return np.zeros((hi - lo, 0, 3))
    noise = np.zeros((hi - lo, inp.n + 1, 3)) if buffer is None else buffer[:hi - lo]
    for j in np.flatnonzero(on):
        # The stream of plant.OdometryNoise for run lo + j: three draws per step, drawn
        # in place (the same numbers as standard_normal((n + 1, 3))).
        rng = np.random.default_rng(int(inp.spec.noise_seed[lo + j]))
        rng.standard_normal(out=noise[j])
    return noise


def _block_noise(inp: _Inputs, lo: int, hi: int) -> np.ndarray:
    """Return the odometry noise of runs lo..hi-1: the kept draws, or drawn now."""
    if inp.noise is not None:
        return inp.noise[lo:hi]
    return _odometry_noise(inp, lo, hi)


def _run_block(run: Any, out: np.ndarray, inp: _Inputs, model: tuple[Any, ...], lo: int,
               hi: int, noise: np.ndarray) -> None:
    """Run runs lo..hi-1 of the batch into ``out`` (runs, signals, n + 1)."""
    spec = inp.spec
    table, omegas, phases, start, end = inp.disturbance
    run(out, inp.select, inp.refs, inp.x0[lo:hi], inp.noise_on[lo:hi], noise,
        spec.odom_noise_xy[lo:hi], spec.odom_noise_theta[lo:hi], *model, inp.mass[lo:hi],
        inp.inertia[lo:hi], int(inp.config.plant.substeps), table[lo:hi], omegas[lo:hi],
        phases[lo:hi], start[lo:hi], end[lo:hi], inp.coef[lo:hi], inp.n, inp.dt)


def _same_but_law(models: Sequence[tuple[Any, ...]]) -> bool:
    """Whether the kernel arguments of :func:`_model` differ in the law code alone."""
    first = models[0]
    return all(m[0] == first[0] and m[2:7] == first[2:7] and np.array_equal(m[7], first[7])
               and m[8] == first[8] for m in models[1:])


def _laws_runner(size: int, threads: int | None, laws: int) -> tuple[Any, int]:
    """(kernel function, runs per call) of :func:`fsmc_ros.core.kernel.run_laws`."""
    from fsmc_ros.core import kernel
    block = max(1, BLOCK // laws)  # the series of as many run-laws as a block of one law
    if (threads is None or threads > 1) and size > 1:
        used = kernel.set_threads(threads or os.cpu_count() or 1)
        if used > 1:
            return kernel.run_laws_parallel, block * used
    return kernel.run_laws_serial, block


def _run_laws_block(run: Any, out: np.ndarray, inp: _Inputs, models: Sequence[tuple[Any, ...]],
                    lo: int, hi: int, noise: np.ndarray) -> None:
    """Run runs lo..hi-1 with every law of ``models`` into ``out`` (runs, laws, signals, n + 1)."""
    spec = inp.spec
    table, omegas, phases, start, end = inp.disturbance
    _, _, kp, lp, rp, dp, _, rows, grid = models[0]
    codes = np.array([m[1] for m in models], dtype=np.int64)
    run(out, inp.select, inp.refs, inp.x0[lo:hi], inp.noise_on[lo:hi], noise,
        spec.odom_noise_xy[lo:hi], spec.odom_noise_theta[lo:hi], codes, kp, lp, rp, dp, rows,
        grid, inp.mass[lo:hi], inp.inertia[lo:hi], int(inp.config.plant.substeps),
        table[lo:hi], omegas[lo:hi], phases[lo:hi], start[lo:hi], end[lo:hi], inp.n, inp.dt)


def _compiling(run: Any, lo: int) -> Any:
    """Around the first block's call of kernel ``run``: say that it compiles, if it does."""
    from fsmc_ros.core import compiled
    return compiled.compiling(run.py_func.__name__) if lo == 0 else contextlib.nullcontext()


def _model(config: Config) -> tuple[Any, ...]:
    from fsmc_ros.core import kernel
    return kernel.model_arguments(config, FuzzyGain(config.fuzzy))


def simulate_batch(runs: Any, spec: BatchSpec | None = None,
                   trajectory: Trajectory | None = None,
                   record: Iterable[str] = SIGNALS,
                   progress: Callable[[int, int], None] | None = None,
                   threads: int | None = None, inputs: _Inputs | None = None) -> BatchResult:
    """
    Run N closed loops; ``runs`` is a sequence of Configs, or one Config with ``spec``.

    ``record`` names the signals kept (of :data:`SIGNALS`, and ``TRUTH_SIGNALS`` for the
    velocity model; ``t`` always); ``progress(k, n)`` is called after each block of runs
    with the share of the steps done. ``threads``: the runs are spread over this many
    threads (default: every core); 1 runs them in this thread (the study's worker
    processes). Every run is the compiled loop of
    :func:`fsmc_ros.core.simulation.simulate`: run i equals the single simulation of the
    same parameters bit for bit. ``inputs`` (:func:`batch_inputs` of a config that differs
    from this one in ``kinematic.*`` alone, the same spec and record) skips their set-up.
    """
    if spec is None:
        config, spec = spec_from_configs(list(runs))
    else:
        config = runs
    if inputs is not None:
        inp = dataclasses.replace(inputs, config=config)
    else:
        inp = _inputs(config, spec, trajectory, record)
    size, n = spec.size, inp.n
    out = np.empty((size, len(inp.order), n + 1))  # contiguous per run and signal
    model = _model(config)
    run, block = _runner(size, threads)
    for lo in range(0, size, block):
        hi = min(size, lo + block)
        with _compiling(run, lo):
            _run_block(run, out[lo:hi], inp, model, lo, hi, _block_noise(inp, lo, hi))
        if progress is not None:
            progress(int(round(n * hi / size)), n)
    data = {s: out[:, j, :].T for j, s in enumerate(inp.order)}
    data['t'] = inp.times
    return BatchResult(data, config, spec, inp.traj.name, inp.traj.form, inp.scale)


def batch_metrics(config: Config, spec: BatchSpec, laws: Sequence[str],
                  progress: Callable[[int, int], None] | None = None,
                  threads: int | None = None, threshold: float | None = None,
                  chatter_cutoff_hz: float | None = None, spectral: bool = True,
                  timings: dict[str, float] | None = None
                  ) -> dict[str, list[dict[str, Any]]]:
    """
    Per law, the metrics of every run, as ``simulate_batch(...).metrics()`` bit for bit.

    For each law: ``simulate_batch(config with kinematic.law = law, spec,
    record=METRIC_SIGNALS).metrics(threshold, chatter_cutoff_hz)`` (the velocity model also
    records :data:`TRUTH_METRIC_SIGNALS`: the true pose's steady error).

    The runs go block by block, every law on a block before the next: the block's odometry
    noise is drawn once for all laws, and only one block's signals are held (a study needs
    the metrics, not the series). The torque robot's laws run together, run by run
    (:func:`fsmc_ros.core.kernel.run_laws`: their steps interleaved, the disturbance
    evaluated once per time for all of them).
    ``progress(k, n)`` as in :func:`simulate_batch`. ``timings``, if given, gets the seconds
    spent simulating (``simulate_s``, odometry noise included) and in the metrics
    (``metrics_s``) added to it.
    """
    clock = time.perf_counter
    spent = {'simulate_s': 0.0, 'metrics_s': 0.0}
    record = METRIC_SIGNALS + (TRUTH_METRIC_SIGNALS if config.plant.model == 'velocity'
                               else ())
    inp = _inputs(config, spec, None, record)
    size, n = spec.size, inp.n
    windows = _windows(config, spec)
    configs = {law: config.with_values(kinematic__law=law) for law in laws}
    models = {law: _model(c) for law, c in configs.items()}
    result: dict[str, list[dict[str, Any]]] = {law: [] for law in laws}
    together = (config.plant.model != 'velocity' and len(laws) > 1
                and _same_but_law([models[law] for law in laws]))
    if together:
        run, block = _laws_runner(size, threads, len(laws))
        out = np.empty((min(size, block), len(laws), len(inp.order), n + 1))
    else:
        run, block = _runner(size, threads)
        out = np.empty((min(size, block), 1, len(inp.order), n + 1))
    noise_buffer = np.empty((min(size, block), n + 1, 3)) if inp.noise_on.any() else None
    for lo in range(0, size, block):
        hi = min(size, lo + block)
        t0 = clock()
        noise = _odometry_noise(inp, lo, hi, noise_buffer)
        if together:
            with _compiling(run, lo):
                _run_laws_block(run, out[:hi - lo], inp, [models[law] for law in laws], lo,
                                hi, noise)
        for j, law in enumerate(laws):
            if not together:
                with _compiling(run, lo + j):
                    _run_block(run, out[:hi - lo, 0], inp, models[law], lo, hi, noise)
            t1 = clock()
            series = out[:hi - lo, j if together else 0]
            data = {s: series[:, i, :].T for i, s in enumerate(inp.order)}
            data['t'] = inp.times
            result[law] += _run_metrics(data, configs[law], windows[lo:hi], threshold,
                                        chatter_cutoff_hz, spectral)
            t2 = clock()
            spent['simulate_s'] += t1 - t0
            spent['metrics_s'] += t2 - t1
            t0 = t2
        if progress is not None:
            progress(int(round(n * hi / size)), n)
    if timings is not None:
        for key, value in spent.items():
            timings[key] = timings.get(key, 0.0) + value
    return result


def prepare_metrics(config: Config, spec: BatchSpec, laws: Sequence[str],
                    threads: int | None = None) -> None:
    """
    Compile (or load) what ``batch_metrics(config, spec, laws, threads=threads)`` runs.

    The same call on two steps of the first two runs: the same kernels with the same
    argument types; and the metric passes, compiled meanwhile in a child process
    (:func:`fsmc_ros.core.compiled.compile_aside`). A study calls it before its workers
    fork, so that they inherit the compiled code instead of each compiling it.
    """
    from fsmc_ros.core import compiled
    from fsmc_ros.core.metrics import compiled_passes
    dt = config.scenario.dt
    short = config.with_values(scenario__duration=2.0 * dt)
    # The metric passes compile in a child on another core while this process compiles the
    # kernel (the two runs' metrics here take the passes as written meanwhile).
    aside = compiled.compile_aside(['passes'])
    batch_metrics(short, spec.subset(0, min(2, spec.size)), laws, threads=threads,
                  spectral=False)
    compiled.join_aside(aside)
    compiled_passes()


def prepare_batch(config: Config, spec: BatchSpec, threads: int | None = None) -> None:
    """
    Compile (or load) what ``simulate_batch(config, spec, threads=threads)`` runs.

    As :func:`prepare_metrics`, for the batches of a tuning (the metric signals, their
    metrics): two steps of the first two runs.
    """
    from fsmc_ros.core import compiled
    from fsmc_ros.core.metrics import compiled_passes
    short = config.with_values(scenario__duration=2.0 * config.scenario.dt)
    aside = compiled.compile_aside(['passes'])
    simulate_batch(short, spec.subset(0, min(2, spec.size)), record=METRIC_SIGNALS,
                   threads=threads).metrics(spectral=False)
    compiled.join_aside(aside)
    compiled_passes()


__all__ = ['base_tables', 'batch_inputs', 'batch_metrics', 'BatchResult', 'BLOCK',
           'disturbance_tables', 'BatchSpec', 'ChannelArrays', 'METRIC_SIGNALS',
           'NOISE_KEEP_BYTES', 'PER_RUN_KEYS', 'prepare_batch', 'prepare_metrics',
           'simulate_batch', 'spec_from_configs']
