"""
Batch closed loop: N runs of one scenario advanced together as numpy arrays.

The runs share the trajectory, the gains (and so the law), the step and the duration; each
run has its own initial error, disturbance channels (shape, amplitude, timing, frequency,
phase, noise seed), true mass and inertia, and odometry noise. Every step does exactly what
:func:`fsmc_ros.core.simulation.simulate` does, on arrays of one entry per run, through the
controllers and the plant in their ``batch=True`` form: run i of a batch equals the single
simulation of the same parameters to rounding (the tests hold it to 1e-12).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np

from fsmc_ros.core.base import delay_substeps, VelocityBase
from fsmc_ros.core.config import flatten
from fsmc_ros.core.disturbance import NOISE_COMPONENTS
from fsmc_ros.core.dynamic import DynamicController
from fsmc_ros.core.kinematic import KinematicController
from fsmc_ros.core.limits import controller_limits
from fsmc_ros.core.params import ChannelParams, Config, DisturbanceParams
from fsmc_ros.core.plant import Plant
from fsmc_ros.core.simulation import (build_trajectory, closed_loop, closed_loop_velocity,
                                      metric_series, SIGNALS, step_count,
                                      TRUTH_SIGNALS)
from fsmc_ros.core.trajectory import resolve_initial_error, TimeScale, Trajectory

SHAPES = ('none', 'sine', 'step', 'noise')
# Signals the metrics need; the default record of a batch.
METRIC_SIGNALS = ('x_e', 'y_e', 'theta_e', 'v_c', 'omega_c', 'tau_r', 'tau_l')
# Flat parameter names that may differ between the runs of one batch.
PER_RUN_KEYS = ('scenario.initial_error', 'plant.mass_scale', 'plant.inertia_scale',
                'plant.odom_noise_xy', 'plant.odom_noise_theta', 'plant.noise_seed',
                'base.wheel_time_constant', 'base.delay_steps', 'base.delay',
                'base.slip_right', 'base.slip_left', 'base.encoder_ticks_per_rev')
# BatchSpec fields of the velocity base (None: the shared config's value for every run).
BASE_FIELDS = ('wheel_time_constant', 'delay_steps', 'delay', 'slip_right', 'slip_left',
               'encoder_ticks_per_rev')
_NOISE_CHUNK = 512  # control steps of odometry noise drawn at once per run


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
    def from_params(cls, channels: Sequence[ChannelParams]) -> 'ChannelArrays':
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
    disturbance: Dict[str, ChannelArrays]  # keyed by DisturbanceParams.CHANNELS
    # Velocity base (plant.model: velocity), None for the shared config's value:
    wheel_time_constant: Optional[np.ndarray] = None  # [s]
    delay_steps: Optional[np.ndarray] = None           # whole control steps
    delay: Optional[np.ndarray] = None                 # [s]
    slip_right: Optional[np.ndarray] = None            # slip ratio
    slip_left: Optional[np.ndarray] = None             # slip ratio
    encoder_ticks_per_rev: Optional[np.ndarray] = None  # 0: exact angles

    @property
    def size(self) -> int:
        """Return the number of runs N."""
        return int(len(self.mass_scale))

    def run_config(self, base: Config, i: int) -> Config:
        """Return the single-run Config of run i (base plus the per-run values)."""
        err: Any = [float(v) for v in self.initial_error[i]]
        sc = base.scenario
        paper = resolve_initial_error(sc.trajectory, 'auto')
        if sc.initial_error == 'auto' and tuple(err) == paper:
            err = 'auto'
        dotted: Dict[str, Any] = {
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
                ) -> List[Tuple[float, float]]:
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


def spec_from_configs(configs: Sequence[Config]) -> Tuple[Config, BatchSpec]:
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


class BatchChannel:
    """A disturbance channel evaluated at one time t for all runs (the arithmetic of Channel)."""

    def __init__(self, arrays: ChannelArrays) -> None:
        on = arrays.active()
        self.any = bool(on.any())
        self.start = np.where(on, arrays.start, math.inf)
        self.end = np.where(on, arrays.end, -math.inf)
        self.t_min = float(self.start.min()) if self.any else math.inf
        self.t_max = float(self.end.max()) if self.any else -math.inf
        self.amplitude = arrays.amplitude
        self.frequency = arrays.frequency
        self.phase = arrays.phase
        self.is_sine = on & (arrays.shape == SHAPES.index('sine'))
        self.is_step = on & (arrays.shape == SHAPES.index('step'))
        self.is_noise = on & (arrays.shape == SHAPES.index('noise'))
        self.has_sine, self.has_step = bool(self.is_sine.any()), bool(self.is_step.any())
        self.has_noise = bool(self.is_noise.any())
        if self.has_noise:
            # The same draws as disturbance.Channel: uniform frequencies, then phases.
            self._noise_runs = np.flatnonzero(self.is_noise)
            k = len(self._noise_runs)
            omegas = np.zeros((NOISE_COMPONENTS, k))
            phases = np.zeros((NOISE_COMPONENTS, k))
            for j, i in enumerate(self._noise_runs):
                rng = np.random.default_rng(int(arrays.seed[i]))
                freqs = rng.uniform(0.0, arrays.bandwidth[i], NOISE_COMPONENTS)
                omegas[:, j] = 2.0 * math.pi * freqs
                phases[:, j] = rng.uniform(0.0, 2.0 * math.pi, NOISE_COMPONENTS)
            self._omegas, self._phases = omegas, phases
            self._noise_gain = arrays.amplitude[self._noise_runs] * math.sqrt(
                2.0 / NOISE_COMPONENTS)
            self._size = len(on)

    def __call__(self, t: float) -> Any:
        """Values at t [s] of every run (0 outside a run's window)."""
        if not self.t_min < t < self.t_max:
            return 0.0
        on = (t > self.start) & (t < self.end)
        value = 0.0
        if self.has_sine:
            value = value + np.where(self.is_sine,
                                     self.amplitude * np.sin(self.frequency * t + self.phase),
                                     0.0)
        if self.has_step:
            value = value + np.where(self.is_step, self.amplitude, 0.0)
        if self.has_noise:
            # cumsum adds the components one after the other, the order of Channel's loop.
            acc = np.cumsum(np.sin(self._omegas * t + self._phases), axis=0)[-1]
            noise = np.zeros(self._size)
            noise[self._noise_runs] = self._noise_gain * acc
            value = value + noise
        return value * on


class BatchDisturbance:
    """The four channels of N runs: ``(dv, d_omega, R_v, R_omega) = d(t)`` as arrays."""

    def __init__(self, channels: Dict[str, ChannelArrays]) -> None:
        self.channels = [BatchChannel(channels[ch]) for ch in DisturbanceParams.CHANNELS]
        self.start = min(c.t_min for c in self.channels)
        self.end = max(c.t_max for c in self.channels)

        self._cache: Dict[float, Tuple[Any, Any, Any, Any]] = {}

    def __call__(self, t: float) -> Tuple[Any, Any, Any, Any]:
        """(dv [m/s], d_omega [rad/s], R_v [N], R_omega [N*m]) at t [s]."""
        if not self.start < t < self.end:
            return 0.0, 0.0, 0.0, 0.0
        # RK4 asks for t, t + h/2 twice and t + h (the next step's t): evaluate each once.
        hit = self._cache.get(t)
        if hit is not None:
            return hit
        if len(self._cache) > 4:
            self._cache.clear()
        dv, dw, rv, rw = (c(t) for c in self.channels)
        self._cache[t] = (dv, dw, rv, rw)
        return dv, dw, rv, rw


class BatchOdometryNoise:
    """Per-run seeded odometry noise, the same stream as ``plant.OdometryNoise`` per run."""

    def __init__(self, spec: BatchSpec, steps: int) -> None:
        self.sigma_xy = spec.odom_noise_xy
        self.sigma_theta = spec.odom_noise_theta
        self.runs = np.flatnonzero((spec.odom_noise_xy > 0.0) | (spec.odom_noise_theta > 0.0))
        self.enabled = len(self.runs) > 0
        self._rngs = [np.random.default_rng(int(spec.noise_seed[i])) for i in self.runs]
        self._steps = steps
        self._n = spec.size
        self._buf = np.zeros((0, 3, self._n))
        self._k = 0

    def sample(self) -> Tuple[Any, Any, Any]:
        """Next (dx [m], dy [m], dtheta [rad]) for every run (zero where disabled)."""
        if self._k >= len(self._buf):
            m = min(_NOISE_CHUNK, max(self._steps, 1))
            buf = np.zeros((m, 3, self._n))
            for j, rng in zip(self.runs, self._rngs):
                buf[:, :, j] = rng.standard_normal((m, 3))
            self._buf, self._k = buf, 0
        n = self._buf[self._k]
        self._k += 1
        return self.sigma_xy * n[0], self.sigma_xy * n[1], self.sigma_theta * n[2]


@dataclasses.dataclass
class BatchResult:
    """Recorded signals of N runs: ``data[name]`` is (steps + 1, N), ``data['t']`` 1-D."""

    data: Dict[str, np.ndarray]
    config: Config
    spec: BatchSpec
    trajectory: str
    reference: str
    time_scale: TimeScale = TimeScale(1.0, '', False)

    @property
    def size(self) -> int:
        """Return the number of runs N."""
        return self.spec.size

    def run(self, i: int) -> Dict[str, np.ndarray]:
        """Return the recorded series of run i as 1-D arrays (the layout of SimResult.data)."""
        return {k: (v if v.ndim == 1 else v[:, i]) for k, v in self.data.items()}

    def metrics(self, threshold: Optional[float] = None,
                chatter_cutoff_hz: Optional[float] = None) -> List[Dict[str, Any]]:
        """Metrics of every run (:func:`fsmc_ros.core.metrics.compute_metrics`)."""
        from fsmc_ros.core.metrics import CHATTER_FREQUENCY_HZ, compute_metrics
        thr = self.config.scenario.threshold if threshold is None else threshold
        fc = CHATTER_FREQUENCY_HZ if chatter_cutoff_hz is None else chatter_cutoff_hz
        return [compute_metrics(metric_series(self.run(i), self.config), w, thr, fc)
                for i, w in enumerate(self.windows())]

    def windows(self) -> List[Tuple[float, float]]:
        """Per run, the disturbance window the plant model feels (see disturbance_window)."""
        if self.config.plant.model == 'velocity':
            return self.spec.windows(DisturbanceParams.KINEMATIC)
        return self.spec.windows()


def simulate_batch(runs: Any, spec: Optional[BatchSpec] = None,
                   trajectory: Optional[Trajectory] = None,
                   record: Iterable[str] = SIGNALS,
                   progress: Optional[Callable[[int, int], None]] = None) -> BatchResult:
    """
    Run N closed loops together; ``runs`` is a sequence of Configs, or one Config with ``spec``.

    ``record`` names the signals kept (of :data:`SIGNALS`; ``t`` always); ``progress(k, n)``
    is called about a hundred times with the step reached.
    """
    if spec is None:
        config, spec = spec_from_configs(list(runs))
    else:
        config = runs
    velocity = config.plant.model == 'velocity'
    known = SIGNALS + TRUTH_SIGNALS if velocity else SIGNALS
    names = set(record) | {'t'}
    unknown = names - set(known)
    if unknown:
        raise ValueError(f'unknown signals to record: {", ".join(sorted(unknown))}')
    sc = config.scenario
    if trajectory is not None:
        traj, scale = trajectory, TimeScale(trajectory.time_scale, '', True)
    else:
        traj, scale = build_trajectory(config)
    dt = sc.dt
    n = step_count(sc.duration, dt)
    size = spec.size
    kin = KinematicController(config.kinematic, config.fuzzy, controller_limits(config),
                              config.robot,
                              batch=True)
    dist = BatchDisturbance(spec.disturbance)
    noise = BatchOdometryNoise(spec, n + 1)
    ref0 = traj.evaluate(0.0)
    err = spec.initial_error
    pose0 = (ref0.x_r - err[:, 0], ref0.y_r - err[:, 1], ref0.theta_r - err[:, 2])
    times = np.arange(n + 1) * dt
    refs = traj.evaluate(times)
    if velocity:
        base = _batch_base(config, spec, dist, dt)
        base.reset(*pose0)
        steps = closed_loop_velocity(kin, base, dist, noise, refs, n, dt)
    else:
        dyn = DynamicController(config.dynamic, config.robot, batch=True)
        plant = Plant(config.robot, config.plant, dist, batch=True,
                      mass=config.robot.mass * spec.mass_scale,
                      inertia=config.robot.inertia * spec.inertia_scale)
        plant.reset(*pose0)
        steps = closed_loop(kin, dyn, plant, dist, noise, refs, n, dt)
    order = [s for s in known if s in names and s != 't']
    data = {s: np.empty((n + 1, size)) for s in order}
    columns = [(known.index(s), data[s]) for s in order]
    every = max(1, (n + 1) // 100)
    for k, row in enumerate(steps):
        for i, arr in columns:
            arr[k] = row[i]
        if progress is not None and (k % every == 0 or k == n):
            progress(k, n)
    data['t'] = times
    return BatchResult(data, config, spec, traj.name, traj.form, scale)


def _batch_base(config: Config, spec: BatchSpec, dist: Any, dt: float) -> VelocityBase:
    """Build the velocity base of a batch, with the per-run lag, delay, slip and encoders."""
    b, size = config.base, spec.size

    def per_run(name: str) -> np.ndarray:
        arr = getattr(spec, name)
        return np.full(size, getattr(b, name)) if arr is None else np.asarray(arr)

    steps, delay = per_run('delay_steps'), per_run('delay')
    delays = np.array([delay_substeps(dataclasses.replace(b, delay_steps=int(k),
                                                          delay=float(d)),
                                      config.plant, dt) for k, d in zip(steps, delay)],
                      dtype=np.int64) if size else np.zeros(0, np.int64)
    return VelocityBase(config.robot, b, config.plant, dist, dt, batch=True,
                        time_constant=per_run('wheel_time_constant').astype(float),
                        delay=delays, slip_right=per_run('slip_right').astype(float),
                        slip_left=per_run('slip_left').astype(float),
                        ticks=per_run('encoder_ticks_per_rev').astype(float))


__all__ = ['BatchDisturbance', 'BatchResult', 'BatchSpec', 'ChannelArrays',
           'METRIC_SIGNALS', 'PER_RUN_KEYS', 'simulate_batch', 'spec_from_configs']
