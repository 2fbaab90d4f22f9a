"""
Identify a velocity base (``plant.model: velocity``) from a log of its commands and odometry.

The model fitted is the package's own base, :func:`fsmc_ros.core.base.velocity_base_step`
and :func:`~fsmc_ros.core.base.velocity_base_odometry` (compiled with the kernel's
functions): the logged commands are replayed through it open loop, from rest, and the
predicted odometry velocities (v, omega) are compared with the logged ones.

Method (doc/identify.md):

* the command delay D (``base.delay_steps`` dt + ``base.delay``) is searched over whole
  internal steps h = dt / ``plant.substeps``: whole odometry steps first, then every internal
  step within one odometry step of the best; each candidate is a
  :func:`scipy.optimize.least_squares` fit of the other parameters;
* the other parameters: ``wheel_time_constant``, ``v_gain``, ``omega_gain``, ``v_bias``,
  ``omega_bias``, ``omega_stiction``, fitted on the first two thirds of each log, the
  residuals of each axis divided by the spread of its measured signal;
* intervals: 95 % (1.96 sigma) from the Jacobian at the optimum, covariance
  s^2 (J^T J)^-1 with s^2 the residual variance; a parameter whose interval is wider than
  :data:`IDENTIFIABLE_HALF_WIDTH` is not identifiable from the log: it is kept at its
  neutral value, the others refitted, and a warning says so; the chosen structure's
  intervals are then widened by sqrt(2 T / dt) (:func:`_correlation_factor`): residuals
  correlated over T hold fewer independent samples than the covariance assumes;
* ``icr_offset`` from the pose (a true-pose odometry only: wheel odometry has no sideways
  motion): the body-frame lateral displacement per step is -icr_offset dtheta;
* the fit of each axis, 100 (1 - ||y - yhat|| / ||y - mean(y)||), on the held-out last third;
* the model's own error (:func:`residual_noise`): the RMS and bandwidth per axis of what the
  base did that the replay did not, where the command is constant and the model has settled,
  for a prediction that carries it as band-limited noise (``disturbance.dv``, ``domega``).

Pure numpy/scipy (numba through the kernel): no ROS.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any
from collections.abc import Sequence

import numpy as np

from fsmc_ros.core import compiled, kernel
from fsmc_ros.core.base import (base_coefficients, COEFFICIENTS, first_order_coefficients,
                                SKID_FIELDS, STRUCTURE_FIELDS, structure_coefficients)
from fsmc_ros.core.params import Config, ConfigError
from fsmc_ros.core.structures import PARENT, STRUCTURES, WHEEL_STRUCTURES
from fsmc_ros.core.workers import worker_defaults


# The parameters of today's structure (first_order) fitted by least squares, in order, and
# those the richer structures add (core/base.py), with start values and bounds.
FITTED = ('wheel_time_constant', 'v_gain', 'omega_gain', 'v_bias', 'omega_bias',
          'omega_stiction')
SECOND_ORDER = ('v_natural_frequency', 'v_damping', 'omega_natural_frequency', 'omega_damping')
BREAKAWAY = ('omega_breakaway', 'omega_kinetic', 'omega_slip_time')
DRIFT = ('drift_x', 'drift_y')
TURN_LAG = ('v_lag_per_turn',)
ALL_FITTED = FITTED + SECOND_ORDER + BREAKAWAY + DRIFT + TURN_LAG
START = {'wheel_time_constant': 0.05, 'v_gain': 1.0, 'omega_gain': 1.0, 'v_bias': 0.0,
         'omega_bias': 0.0, 'omega_stiction': 0.0, 'drift_x': 0.0, 'drift_y': 0.0,
         'v_lag_per_turn': 0.5}
NEUTRAL = {'wheel_time_constant': 0.0, 'v_gain': 1.0, 'omega_gain': 1.0, 'v_bias': 0.0,
           'omega_bias': 0.0, 'omega_stiction': 0.0, 'icr_offset': 0.0, **STRUCTURE_FIELDS}
BOUNDS = {'wheel_time_constant': (0.0, 2.0), 'v_gain': (0.1, 2.0), 'omega_gain': (0.1, 2.0),
          'v_bias': (-1.0, 1.0), 'omega_bias': (-2.0, 2.0), 'omega_stiction': (0.0, 2.0),
          'v_natural_frequency': (0.5, 300.0), 'v_damping': (0.05, 5.0),
          'omega_natural_frequency': (0.5, 300.0), 'omega_damping': (0.05, 5.0),
          'omega_breakaway': (0.0, 2.0), 'omega_kinetic': (0.0, 2.0), 'drift_x': (-1.0, 1.0),
          'drift_y': (-1.0, 1.0), 'v_lag_per_turn': (0.0, 2.0),
          'omega_slip_time': (0.0, 1.0)}
# The typical size of a change of each parameter (least squares' x_scale) [its unit].
X_SCALE = {'wheel_time_constant': 0.05, 'v_natural_frequency': 5.0,
           'omega_natural_frequency': 5.0, 'v_damping': 0.1, 'omega_damping': 0.1,
           'drift_x': 0.01, 'drift_y': 0.01, 'v_lag_per_turn': 0.05,
           'omega_slip_time': 0.02}
# A 95 % interval half as wide as this [unit of the parameter] says the log does not
# determine the parameter.
IDENTIFIABLE_HALF_WIDTH = {'wheel_time_constant': 0.5, 'v_gain': 0.25, 'omega_gain': 0.25,
                           'v_bias': 0.1, 'omega_bias': 0.2, 'omega_stiction': 0.1,
                           'icr_offset': 0.1, 'v_natural_frequency': 20.0,
                           'omega_natural_frequency': 20.0, 'v_damping': 0.5,
                           'omega_damping': 0.5, 'omega_breakaway': 0.1,
                           'omega_kinetic': 0.1, 'drift_x': 0.05, 'drift_y': 0.05,
                           'v_lag_per_turn': 0.25, 'omega_slip_time': 0.25}
# A fitted value this close to a bound (times X_SCALE, else 0.1) sits on it.
AT_BOUND = 1e-4
Z95 = 1.959963984540054   # two-sided 95 % of the normal distribution
CHI2_95 = Z95 ** 2        # 95 % of chi-square with one degree of freedom
MAX_DELAY_S = 0.5         # the longest command delay searched [s]
MIN_SAMPLES = 150         # shortest log (all bags together) [odometry samples]
MIN_DURATION_S = 3.0      # [s]
MIN_SPREAD = {'v': 0.01, 'omega': 0.03}  # least spread (std) of a limited command [m/s, rad/s]
FIT_WARNING_PERCENT = 80.0
MAX_RESCREENS = 3         # delay re-screenings with a fitted turn deadband
STICTION_RESCREEN = 1e-3  # a fitted deadband above this re-screens the delay [rad/s]
ENCODER_SMOOTH_S = 0.1    # moving average of wheel-odometry velocities in the fit [s]
WARMUP_S = 1.0            # residuals skipped at the start of a log that starts moving [s]
MOVING = {'v': 0.01, 'omega': 0.02}  # the log starts moving above these [m/s, rad/s]
AXIS_TOPIC = {'v': 'linear.x', 'omega': 'angular.z'}
AXIS_LIMIT = {'v': 'v_max', 'omega': 'omega_max'}
# Structure selection: the Bayesian information criterion of the held-out residuals,
# n ln(max(RSS / n, RESOLUTION^2)) + k ln(n): residuals below RESOLUTION of each signal's
# spread (the odometry's precision, not the model's) do not count.
RESOLUTION = 1e-3
# The second-order start grid: damping ratios and natural frequencies [rad/s].
GRID_DAMPING = (0.15, 0.3, 0.5, 0.7, 1.0)
GRID_FREQUENCY = tuple(float(f) for f in np.geomspace(3.0, 60.0, 10))
BREAKAWAY_GRID = 30       # breakaway levels screened, up to BREAKAWAY_SHARE of the command
BREAKAWAY_SHARE = 0.8
# The slip times of the breakaway start grid [s]: not 0, where its effect e^(-h / tau) has no
# slope (least squares would not move it); the level found depends on it.
SLIP_GRID = (0.02, 0.1, 0.3)
# The residual noise (residual_noise): samples where the command has been constant and the
# replay stays within a tolerance (a share of the axis's spread) of its final value over the
# rest of the constant command count as steady, in runs of at least RESIDUAL_SEGMENT_S; the
# tightest tolerance of RESIDUAL_SETTLED with at least RESIDUAL_MIN_S of them, else the
# held-out third is used whole.
RESIDUAL_SETTLED = (0.02, 0.05, 0.1, 0.2)
RESIDUAL_SEGMENT_S = 0.5   # [s]
RESIDUAL_MIN_S = 2.0       # [s]
# Topics of the package's controllers and generator: a log that has them is closed loop.
CLOSED_LOOP_TOPICS = ('/kinematic_controller/state', '/dynamic_controller/state', '/reference')
# Without them (another controller): a log whose commands follow the odometry. The share of
# a command's step-to-step change that the past odometry explains beyond the command's own
# past (command_feedback, FEEDBACK_LAGS samples of each; the larger of the two) is 2-7 % on
# excitation logs (the package's base, a MuJoCo skid steer) and 15-81 % on closed-loop runs
# of the package's smooth laws on both. A switching law (smc_sign, 3 %) is not linear in the
# odometry and is not seen.
FEEDBACK_LAGS = 10
CLOSED_LOOP_SHARE = 0.10


def structure_parameters(name: str) -> tuple[str, ...]:
    """Return the base parameters a structure fits (besides the delay and icr_offset)."""
    second, breakaway, drift, turn = STRUCTURES[name]
    names = SECOND_ORDER if second else ('wheel_time_constant',)
    names += TURN_LAG if turn else ()
    names += ('v_gain', 'omega_gain', 'v_bias', 'omega_bias')
    names += BREAKAWAY if breakaway else ('omega_stiction',)
    return names + (DRIFT if drift else ())


def _lineage(name: str) -> list[str]:
    """Return the structures fitted to fit ``name``, from first_order to it."""
    chain = [name]
    while chain[-1] in PARENT:
        chain.append(PARENT[chain[-1]])
    return chain[::-1]


@dataclasses.dataclass(frozen=True)
class Residual:
    """
    The model's own error on one axis, as band-limited noise (:func:`residual_noise`).

    ``rms`` [m/s or rad/s] about ``mean``, ``bandwidth`` [Hz] of the flat band (0, B] of
    the ``noise`` disturbance with the same low-frequency density, ``correlation_s`` the
    integral time of its autocorrelation, ``samples`` the samples it is taken from, ``source``
    'steady' (constant commands, the model settled to within ``settled`` of the axis's
    spread) or 'held_out' (the last third whole).
    """

    rms: float
    bandwidth: float
    mean: float
    correlation_s: float
    samples: int
    source: str
    settled: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """Return the JSON object (``residual.<axis>`` of ``--json``)."""
        return dataclasses.asdict(self)


class IdentificationError(ConfigError):
    """A log that cannot be identified (too short, an axis not excited); one line."""


@dataclasses.dataclass(frozen=True)
class VelocityLog:
    """
    One log on the odometry time base: commands held at each odometry time, and the odometry.

    ``t`` [s] (odometry stamps, from 0), ``v_cmd``, ``omega_cmd`` the latest command at
    each odometry time (zero before the first), ``v``, ``omega`` the odometry's twist,
    ``x``, ``y``, ``theta`` its pose; ``exclude`` (N,) True where a sample is left out of
    the fit and the fit % (a known disturbance the model does not have).
    """

    name: str
    t: np.ndarray
    v_cmd: np.ndarray
    omega_cmd: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    exclude: np.ndarray | None = None
    topics: tuple[str, ...] = ()   # every topic of the bag (closed-loop detection)

    @property
    def dt(self) -> float:
        """Return the median odometry period [s]."""
        if len(self.t) < 2:
            return 0.0
        return round(float(np.median(np.diff(self.t))), 9)  # stamps are whole ns


@dataclasses.dataclass
class Identification:
    """
    The result of :func:`identify`: the fitted base, intervals, fits and the replay.

    ``parameters`` maps ``base.<name>`` to the value (every parameter fitted or judged),
    ``intervals`` the same names to 95 % [lo, hi]; ``predicted`` one dict per log with the
    replayed ``v``, ``omega``, ``x``, ``y``, ``theta``; ``delay_costs`` the cost of each
    delay candidate (internal steps -> cost) of first_order; ``structure`` the structure
    chosen (or forced), ``comparison`` one row per structure fitted (:data:`STRUCTURES`):
    structure, parameters, fit_percent_v, fit_percent_omega, bic, chosen; ``at_bound`` the
    parameters whose fit sits on a bound of their range; ``closed_loop`` the reason the log
    looks closed loop ('' when it does not); ``interval_inflation`` the factor
    sqrt(2 T / dt) (at least 1) the intervals are widened by for the residuals' correlation.
    """

    parameters: dict[str, float]
    intervals: dict[str, list[float]]
    fit_percent_v: float
    fit_percent_omega: float
    samples: int
    warnings: list[str]
    observed: dict[str, float]
    delay_total_s: float
    dt: float
    substeps: int
    config: Config
    logs: list[VelocityLog]
    predicted: list[dict[str, np.ndarray]]
    delay_costs: dict[int, float]
    not_identifiable: list[str]
    structure: str = 'first_order'
    comparison: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    at_bound: list[str] = dataclasses.field(default_factory=list)
    closed_loop: str = ''
    residual: dict[str, Residual] = dataclasses.field(default_factory=dict)
    interval_inflation: float = 1.0

    def disturbance(self, seed: int = 0) -> dict[str, Any]:
        """
        Return the overrides that carry :attr:`residual` as noise (``Config.with_values``).

        ``disturbance.dv`` and ``domega`` become ``noise`` of the residual's RMS and bandwidth,
        on for the whole run; the seeds of the two channels are ``2 seed + 1`` and
        ``2 seed + 2`` (independent); the torque channels off.
        """
        out: dict[str, Any] = {'disturbance__r_v__amplitude': 0.0,
                               'disturbance__r_omega__amplitude': 0.0}
        for k, (channel, axis) in enumerate((('dv', 'v'), ('domega', 'omega'))):
            r = self.residual.get(axis)
            out.update({f'disturbance__{channel}__{name}': value for name, value in (
                ('shape', 'noise'), ('amplitude', r.rms if r else 0.0),
                ('bandwidth', r.bandwidth if r else 1.0), ('seed', 2 * seed + k + 1),
                ('start', 0.0), ('end', math.inf))})
        return out

    def residual_yaml(self) -> str:
        """
        Return the section of ``identified.yaml`` that keeps :attr:`residual` (doc/identify.md).

        A node section ``identified_residual`` of undotted names: the config loader and the
        nodes ignore it; its header gives the ``-p`` that simulate the model with its error.
        """
        if not self.residual:
            return ''
        args = []
        lines = ["# The model's own error (fsmc_ros.core.identify.residual_noise): what the base",
                 '# did that the replay did not, at constant commands once the model settled,',
                 "# as band-limited noise (RMS about each command's mean, bandwidth",
                 '# B = 1 / (4 T), T the integral time of its autocorrelation). Not applied',
                 '# by this file; to simulate the base with it (fsmc calibrate predicts with',
                 '# it, median of 5 seeds):']
        for channel, axis in (('dv', 'v'), ('domega', 'omega')):
            r = self.residual[axis]
            args.append(f'-p disturbance.{channel}.shape:=noise -p disturbance.{channel}.'
                        f'amplitude:={r.rms:.4g} -p disturbance.{channel}.bandwidth:='
                        f'{r.bandwidth:.4g} -p disturbance.{channel}.start:=0.0 '
                        f'-p disturbance.{channel}.end:=.inf')
        lines += [f'#   {a}' for a in args]
        lines += ['identified_residual:', '  ros__parameters:']
        for axis, r in self.residual.items():
            unit = 'm/s' if axis == 'v' else 'rad/s'
            lines += [f'    {axis}_rms: {r.rms!r}  # [{unit}]',
                      f'    {axis}_bandwidth: {r.bandwidth!r}  # [Hz]',
                      f'    {axis}_mean: {r.mean!r}  # [{unit}] (not in the noise)',
                      f'    {axis}_correlation_s: {r.correlation_s!r}  # [s]',
                      f'    {axis}_samples: {r.samples}',
                      f'    {axis}_source: {r.source}  # steady or held_out',
                      f'    {axis}_settled: {r.settled!r}  # share of the spread']
        return '\n'.join(lines) + '\n'

    @property
    def wheel_separation_multiplier(self) -> float:
        """Return what diff_drive_controller needs to turn at the commanded rate: 1/omega_gain."""
        return 1.0 / self.parameters['base.omega_gain']

    def to_dict(self) -> dict[str, Any]:
        """Return the JSON object of ``fsmc identify --json``."""
        out: dict[str, Any] = dict(self.parameters)
        out.update({'fit_percent_v': self.fit_percent_v,
                    'fit_percent_omega': self.fit_percent_omega,
                    'wheel_separation_multiplier': self.wheel_separation_multiplier,
                    'samples': self.samples, 'warnings': list(self.warnings),
                    'intervals': {k: list(v) for k, v in self.intervals.items()},
                    'delay_total_s': self.delay_total_s, 'dt': self.dt,
                    'not_identifiable': list(self.not_identifiable),
                    'structure': self.structure,
                    'comparison': [dict(row) for row in self.comparison],
                    'at_bound': list(self.at_bound), 'closed_loop': self.closed_loop,
                    'interval_inflation': self.interval_inflation,
                    'residual': {k: r.to_dict() for k, r in self.residual.items()}})
        out.update({f'observed.{k}': v for k, v in self.observed.items()})
        return out


class _Model:
    """The base of a config with some parameters free: replays the logs for a vector."""

    def __init__(self, config: Config, logs: Sequence[VelocityLog], dt: float) -> None:
        self.config = config
        self.logs = list(logs)
        self.dt = dt
        self.rp = kernel.gains(config.robot, kernel.RobotGains)
        self.bp = kernel.gains(config.base, kernel.BaseGains)
        # ticks 0: the encoders' quantization is noise of the measurement, not of the model
        self.coef0 = np.array(base_coefficients(config.base, config.plant, dt, ticks=0.0),
                              dtype=float)
        self.h = float(self.coef0[1])
        self.substeps = int(self.coef0[0])

    def coefficients(self, values: dict[str, float], delay: int,
                     pose: bool = True) -> np.ndarray:
        """Return the coefficients of :func:`velocity_base_step` for these values."""
        tc = values['wheel_time_constant']
        coef = np.array(base_coefficients(self.config.base, self.config.plant, self.dt,
                                          time_constant=tc, delay=delay, ticks=0.0),
                        dtype=float)
        # the fitted classes in their slots of base.COEFFICIENTS (the sideways slide moves only
        # the pose: the XY path of the replay); the skid step always, whatever the values
        for name in SKID_FIELDS:
            coef[COEFFICIENTS.index(name)] = values.get(name, SKID_FIELDS[name])
        coef[COEFFICIENTS.index('skid')] = 1.0
        axes = COEFFICIENTS.index('axes')
        coef[axes:] = structure_coefficients(
            {n: float(values.get(n, v)) for n, v in STRUCTURE_FIELDS.items()},
            float(coef[1]), tuple(float(c) for c in first_order_coefficients(
                coef[4], coef[5], coef[6], coef[7])))
        coef[COEFFICIENTS.index('pose')] = 1.0 if pose else 0.0
        return coef

    def replay(self, values: dict[str, float], delay: int,
               pose: bool = False) -> list[np.ndarray]:
        """
        Return each log's replayed odometry, rows x, y, theta, v, omega.

        Without ``pose`` the position rows are those of the start (only the heading and the
        velocities are integrated: the fit compares velocities).
        """
        coef = self.coefficients(values, delay, pose)
        outs = []
        for log in self.logs:
            out = np.empty((5, len(log.t)))
            with compiled.compiling('replay_base'):
                kernel.replay_base(out, np.ascontiguousarray(log.v_cmd, dtype=float),
                                   np.ascontiguousarray(log.omega_cmd, dtype=float), self.rp,
                                   self.bp, coef, self.dt,
                                   np.array([log.x[0], log.y[0], log.theta[0]], dtype=float))
            outs.append(out)
        return outs


def _masks(logs: Sequence[VelocityLog], dt: float) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Return each log's training (first two thirds) and held-out (last third) masks."""
    train, test = [], []
    for log in logs:
        n = len(log.t)
        use = np.ones(n, dtype=bool)
        use[0] = False
        if log.exclude is not None:
            use &= ~log.exclude
        if abs(log.v[0]) > MOVING['v'] or abs(log.omega[0]) > MOVING['omega']:
            use &= log.t - log.t[0] >= WARMUP_S
        cut = (2 * n) // 3
        a, b = use.copy(), use.copy()
        a[cut:] = False
        b[:cut] = False
        train.append(a)
        test.append(b)
    return train, test


def smooth(y: np.ndarray, width: int) -> np.ndarray:
    """Return the centred moving average of ``width`` samples (1: y itself; edges shorter)."""
    if width <= 1:
        return y
    kernel_ = np.ones(width)
    return np.convolve(y, kernel_, 'same') / np.convolve(np.ones_like(y), kernel_, 'same')


def fit_percent(y: np.ndarray, yhat: np.ndarray) -> float:
    """Return 100 (1 - ||y - yhat|| / ||y - mean(y)||) (normalized RMSE fit, %)."""
    den = float(np.linalg.norm(y - np.mean(y)))
    if den == 0.0:
        return 100.0 if float(np.linalg.norm(y - yhat)) == 0.0 else -math.inf
    return 100.0 * (1.0 - float(np.linalg.norm(y - yhat)) / den)


def check_excitation(logs: Sequence[VelocityLog], config: Config) -> None:
    """Raise :class:`IdentificationError` naming the axis a log does not excite."""
    n = sum(len(log.t) for log in logs)
    duration = sum(float(log.t[-1] - log.t[0]) for log in logs if len(log.t))
    if n < MIN_SAMPLES or duration < MIN_DURATION_S:
        raise IdentificationError(
            f'too short to identify v and omega: {n} odometry samples over {duration:.3g} s '
            f'(need at least {MIN_SAMPLES} samples and {MIN_DURATION_S:g} s)')
    for axis in ('v', 'omega'):
        cmd = np.concatenate([getattr(log, f'{axis}_cmd') for log in logs])
        limit = float(getattr(config.base, AXIS_LIMIT[axis]))
        limited = np.clip(cmd, -limit, limit)
        unit = 'm/s' if axis == 'v' else 'rad/s'
        spread = float(np.std(limited))
        if spread >= MIN_SPREAD[axis] and np.ptp(limited) > 0.0:
            continue
        if float(np.std(cmd)) >= MIN_SPREAD[axis]:
            why = (f'the commands are saturated at the base\'s limit base.{AXIS_LIMIT[axis]} = '
                   f'{limit:g} {unit}')
        else:
            why = f'the command is constant ({float(np.mean(cmd)):.3g} {unit})'
        raise IdentificationError(
            f'the {axis} axis cannot be identified: {why}; /cmd_vel {AXIS_TOPIC[axis]} needs '
            f'a spread of at least {MIN_SPREAD[axis]:g} {unit} (steps, a chirp: '
            'the excitation node)')


def _observed(logs: Sequence[VelocityLog], dt: float) -> dict[str, float]:
    """Return the observed limits: peak |v|, |omega|, |dv/dt|, |d omega/dt| and commands'."""
    v = np.concatenate([log.v for log in logs])
    w = np.concatenate([log.omega for log in logs])
    dv = np.concatenate([np.diff(log.v) / dt for log in logs])
    dw = np.concatenate([np.diff(log.omega) / dt for log in logs])
    vc = np.concatenate([log.v_cmd for log in logs])
    wc = np.concatenate([log.omega_cmd for log in logs])
    return {'v_max': float(np.max(np.abs(v))), 'omega_max': float(np.max(np.abs(w))),
            'accel_v_max': float(np.max(np.abs(dv))),
            'accel_omega_max': float(np.max(np.abs(dw))),
            'cmd_v_max': float(np.max(np.abs(vc))), 'cmd_omega_max': float(np.max(np.abs(wc)))}


def _icr_offset(logs: Sequence[VelocityLog], train: Sequence[np.ndarray],
                drift: tuple[float, float] = (0.0, 0.0)
                ) -> tuple[float | None, float, str | None]:
    """
    Return icr_offset [m] and its 95 % half width from the pose, or (None, inf, why not).

    Per step, the displacement across the heading (body y) is -icr_offset dtheta for the
    model's sideways slide v_y = -icr_offset omega (least squares over the training steps),
    after the world-frame drift (c_x, c_y) [m/s]'s own, (-sin(theta) c_x + cos(theta) c_y) dt.
    """
    lat, dth = [], []
    for log, use in zip(logs, train):
        th = np.unwrap(log.theta)
        mid = 0.5 * (th[1:] + th[:-1])
        dx = np.diff(log.x) - drift[0] * np.diff(log.t)
        dy = np.diff(log.y) - drift[1] * np.diff(log.t)
        keep = use[1:]
        lat.append((-np.sin(mid) * dx + np.cos(mid) * dy)[keep])
        dth.append(np.diff(th)[keep])
    a, b = np.concatenate(dth), np.concatenate(lat)
    if float(np.max(np.abs(b))) < 1e-9:
        return None, math.inf, ('base.icr_offset is not identifiable from this log: its pose '
                                'never moves sideways (wheel odometry; record a localisation '
                                'or ground truth as /odom with base.odometry: truth)')
    sa = float(a @ a)
    if sa < 1e-6:
        return None, math.inf, 'base.icr_offset is not identifiable from this log: no turning'
    icr = -float(a @ b) / sa
    res = b + icr * a
    s2 = float(res @ res) / max(len(a) - 1, 1)
    return icr, Z95 * math.sqrt(s2 / sa), None


def _steady(log: VelocityLog, pred: dict[str, np.ndarray], use: np.ndarray,
            scale: dict[str, float], tolerance: float) -> list[np.ndarray]:
    """Return the index runs of ``log`` where the command is constant, not zero, and settled."""
    n = len(log.t)
    cmd = np.column_stack([log.v_cmd, log.omega_cmd])
    change = np.ones(n, dtype=bool)
    change[1:] = np.any(np.abs(np.diff(cmd, axis=0)) > 1e-12, axis=1)
    starts = np.flatnonzero(change)
    ends = np.append(starts[1:], n)
    runs = []
    least = max(int(round(RESIDUAL_SEGMENT_S / log.dt)), 10)
    for a, b in zip(starts, ends):
        if not np.any(cmd[a] != 0.0):
            continue   # at rest: a base that does not move does not jitter either
        settled = np.ones(b - a, dtype=bool)
        for axis in ('v', 'omega'):
            y = pred[axis][a:b]
            # settled from k on: the rest of the run stays within the tolerance of its end
            far = np.abs(y - y[-1]) > tolerance * scale[axis]
            last = np.flatnonzero(far)
            if len(last):
                settled[:last[-1] + 1] = False
        idx = np.arange(a, b)[settled & use[a:b]]
        if len(idx) >= least and np.all(np.diff(idx) == 1):
            runs.append(idx)
    return runs


def _noise_of(parts: Sequence[np.ndarray], dt: float, source: str) -> Residual:
    """RMS about each part's mean, pooled, and the bandwidth of its autocorrelation time."""
    n = sum(len(p) for p in parts)
    mean = float(np.mean(np.concatenate(parts)))
    devs = [p - np.mean(p) for p in parts]
    ss = float(sum(d @ d for d in devs))
    rms = math.sqrt(ss / max(n - len(parts), 1))
    if ss <= 0.0:
        return Residual(0.0, 0.5 / dt, mean, 0.0, n, source)
    top = max(len(d) for d in devs) // 2
    acf = np.zeros(top)
    for d in devs:
        full = np.correlate(d, d, 'full')[len(d) - 1:len(d) - 1 + top]
        acf[:len(full)] += full
    rho = acf / ss
    zero = np.flatnonzero(rho <= 0.0)
    stop = int(zero[0]) if len(zero) else top
    t_int = dt * (0.5 + float(np.sum(rho[1:stop])))
    bandwidth = min(1.0 / (4.0 * t_int), 0.5 / dt)
    return Residual(rms, bandwidth, mean, t_int, n, source)


def residual_noise(logs: Sequence[VelocityLog], predicted: Sequence[dict[str, np.ndarray]],
                   use: Sequence[np.ndarray], test: Sequence[np.ndarray],
                   scale: dict[str, float], width: int = 1) -> dict[str, Residual]:
    """
    Return the model's own error per axis ('v', 'omega') as band-limited noise.

    The residual r = y - yhat of the replay (after the fit's moving average for wheel
    odometry) where the command is constant and not zero (a base at rest does not jitter)
    and the replay has settled (within a share of the axis's spread of its final value for
    the rest of that command, runs of at least :data:`RESIDUAL_SEGMENT_S`; the tightest
    tolerance of :data:`RESIDUAL_SETTLED` that finds :data:`RESIDUAL_MIN_S`): what the base
    does that no command explains (a contact's jitter), without the model's error on the
    transients of the excitation, which a closed-loop run on smooth commands does not have
    (doc/identify.md).
    With less than :data:`RESIDUAL_MIN_S` of such samples, the held-out third whole (an upper
    bound: the model's error on the transients included). The RMS is about each run's mean
    (a constant offset is a bias, not noise), pooled; the bandwidth B = 1 / (4 T), T the
    integral of the pooled autocorrelation to its first zero: the flat band (0, B] of the
    ``noise`` disturbance has T = 1 / (4 B), so B matches the residual's power density at
    low frequencies (4 rms^2 T), what a loop slower than B integrates into its error.
    """
    dt = float(np.median([log.dt for log in logs]))
    res = {axis: [smooth(getattr(log, axis), width) - smooth(p[axis], width)
                  for log, p in zip(logs, predicted)] for axis in ('v', 'omega')}
    for tolerance in RESIDUAL_SETTLED:
        runs = [_steady(log, p, u, scale, tolerance) for log, p, u in zip(logs, predicted, use)]
        if sum(len(r) for rs in runs for r in rs) * dt >= RESIDUAL_MIN_S:
            return {axis: dataclasses.replace(_noise_of(
                [res[axis][i][r] for i, rs in enumerate(runs) for r in rs], dt, 'steady'),
                settled=tolerance) for axis in ('v', 'omega')}
    return {axis: _noise_of([r[m] for r, m in zip(res[axis], test) if np.any(m)], dt,
                            'held_out') for axis in ('v', 'omega')}


def replay_log(config: Config, log: VelocityLog) -> dict[str, Any]:
    """
    Replay a log's commands open loop through the base of ``config``; the fit per axis.

    What ``fsmc sim --config IDENTIFIED.yaml --replay BAG`` prints: the predicted odometry
    (``v``, ``omega``, ``x``, ``y``, ``theta``) at the log's times, and the fit % of v and
    omega over the samples not excluded (the comparison of :func:`identify`).
    """
    from fsmc_ros.core.base import delay_substeps
    dt = log.dt
    config = config.with_values(plant__model='velocity', scenario__dt=dt)
    model = _Model(config, [log], dt)
    b = config.base
    values = {'wheel_time_constant': b.wheel_time_constant,
              **{name: float(getattr(b, name)) for name in SKID_FIELDS},
              **{name: float(getattr(b, name)) for name in STRUCTURE_FIELDS}}
    out = model.replay(values, delay_substeps(b, config.plant, dt), pose=True)[0]
    keep = np.ones(len(log.t), bool) if log.exclude is None else ~log.exclude
    width = 1 if b.odometry == 'truth' else max(int(round(ENCODER_SMOOTH_S / dt)), 1)
    fits = [fit_percent(smooth(y, width)[keep], smooth(p, width)[keep])
            for y, p in ((log.v, out[3]), (log.omega, out[4]))]
    predicted = dict(zip(('x', 'y', 'theta', 'v', 'omega'), out))
    return {'predicted': predicted, 'fit_percent_v': fits[0], 'fit_percent_omega': fits[1],
            'samples': int(keep.sum())}


@dataclasses.dataclass
class _Fit:
    """One structure fitted: delay [internal steps], values, intervals, held-out fit."""

    structure: str
    delay: int
    values: dict[str, float]
    intervals: dict[str, list[float]]
    warnings: list[str]
    not_identifiable: list[str]
    at_bound: list[str]
    parameters: int                 # k of the criterion: the delay and the free parameters
    costs: dict[int, float] = dataclasses.field(default_factory=dict)
    fits: dict[str, float] = dataclasses.field(default_factory=dict)
    bic: float = math.inf
    inflation: float = 1.0          # of the intervals in _significant (_correlation_factor)


class _Fitter:
    """The least-squares problems of :func:`identify` on one set of logs and masks."""

    def __init__(self, model: _Model, logs: Sequence[VelocityLog], train: list[np.ndarray],
                 test: list[np.ndarray], width: int, max_delay_s: float) -> None:
        self.model = model
        self.logs = list(logs)
        self.train, self.test = train, test
        self.width = width
        self.top = max(1, int(round(max_delay_s / model.h)))
        y_v = [log.v for log in logs]
        y_w = [log.omega for log in logs]
        tv = np.concatenate([y[m] for y, m in zip(y_v, train)])
        tw = np.concatenate([y[m] for y, m in zip(y_w, train)])
        self.scale = {'v': max(float(np.std(tv)), 1e-3), 'omega': max(float(np.std(tw)), 1e-3)}
        # wheel odometry: each velocity is a difference of quantized angles, whose error is
        # as large as the signal at small speeds; measured and predicted are compared after
        # the same moving average (ENCODER_SMOOTH_S), which leaves the model's response
        # comparable
        self.y = {'v': [smooth(y, width) for y in y_v], 'omega': [smooth(y, width) for y in y_w]}

    @staticmethod
    def values_of(p: np.ndarray, names: Sequence[str], fixed: dict[str, float]
                  ) -> dict[str, float]:
        """Return ``fixed`` with the free ``names`` set to ``p``."""
        values = dict(fixed)
        values.update(dict(zip(names, (float(x) for x in p))))
        return values

    def residuals(self, values: dict[str, float], delay: int,
                  masks: Sequence[np.ndarray] | None = None) -> np.ndarray:
        """Return the residuals of v and omega, each over its measured spread, on ``masks``."""
        masks = self.train if masks is None else masks
        outs = self.model.replay(values, delay)
        parts = []
        for out, m, yv, yw in zip(outs, masks, self.y['v'], self.y['omega']):
            parts.append((smooth(out[3], self.width)[m] - yv[m]) / self.scale['v'])
            parts.append((smooth(out[4], self.width)[m] - yw[m]) / self.scale['omega'])
        return np.concatenate(parts)

    def lsq(self, names: Sequence[str], delay: int, fixed: dict[str, float],
            x0: np.ndarray | None = None, max_nfev: int = 200) -> Any:
        """Fit ``names`` at ``delay`` by bounded least squares (trf) from x0 (or ``fixed``)."""
        from scipy.optimize import least_squares
        names = list(names)
        lo = np.array([BOUNDS[n][0] for n in names])
        hi = np.array([BOUNDS[n][1] for n in names])
        if 'omega_kinetic' in names:   # at most the breakaway level (fixed meanwhile)
            hi[names.index('omega_kinetic')] = max(fixed['omega_breakaway'], 1e-9)
        if x0 is None:
            x0 = np.array([fixed[n] for n in names], dtype=float)
        x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
        return least_squares(
            lambda p: self.residuals(self.values_of(p, names, fixed), delay), x0,
            bounds=(lo, hi), x_scale=np.array([X_SCALE.get(n, 0.1) for n in names]),
            method='trf', xtol=1e-8, ftol=1e-8, max_nfev=max_nfev, tr_solver='lsmr')

    def project(self, values: dict[str, float], delay: int,
                linear: Sequence[str] = ('v', 'omega')
                ) -> tuple[dict[str, float], dict[str, float]]:
        """
        Return each axis's cost and the values, gains and biases of ``linear`` solved for.

        The replayed response is affine in the gain and bias of an axis (y = g u + b, u the
        response with g = 1, b = 0): those are solved for exactly (clipped to their bounds).
        """
        values = dict(values)
        for axis in linear:
            values.update({f'{axis}_gain': 1.0, f'{axis}_bias': 0.0})
        outs = self.model.replay(values, delay)
        costs = {}
        for axis, row in (('v', 3), ('omega', 4)):
            u = np.concatenate([smooth(out[row], self.width)[m]
                                for out, m in zip(outs, self.train)])
            y = np.concatenate([yy[m] for yy, m in zip(self.y[axis], self.train)])
            if axis in linear:
                a = np.column_stack([u, np.ones_like(u)])
                g, b = np.linalg.lstsq(a, y, rcond=None)[0]
                values[f'{axis}_gain'] = float(np.clip(g, *BOUNDS[f'{axis}_gain']))
                values[f'{axis}_bias'] = float(np.clip(b, *BOUNDS[f'{axis}_bias']))
                u = values[f'{axis}_gain'] * u + values[f'{axis}_bias']
            costs[axis] = 0.5 * float(np.sum(((u - y) / self.scale[axis]) ** 2))
        return costs, values

    def first_order(self, names: list[str], fixed: dict[str, float]
                    ) -> tuple[int, Any, dict[int, float]]:
        """
        Search the delay of first_order and fit it: (delay, least-squares result, costs).

        Whole odometry steps, then every internal step within one step of the best, each
        screened (the lag by a bounded scalar search, the gains and biases solved); a full
        least-squares fit at the best; with a turn deadband fitted, the steps within one
        odometry step are screened again with it, until the best delay stays (the deadband
        is what the screening leaves out).
        """
        from scipy.optimize import minimize_scalar
        s = self.model.substeps
        top = self.top
        costs: dict[int, float] = {}
        starts: dict[int, dict[str, float]] = {}
        stiction = 0.0
        linear = ('v', 'omega') if 'v_gain' in names else ()

        def screen(delay: int) -> tuple[float, dict[str, float]]:
            neutral = dict(fixed, omega_stiction=stiction)

            def cost(tc: float) -> tuple[float, dict[str, float]]:
                c, values = self.project(dict(neutral, wheel_time_constant=tc), delay, linear)
                return c['v'] + c['omega'], values

            if 'wheel_time_constant' not in names:
                return cost(fixed['wheel_time_constant'])
            r = minimize_scalar(lambda tc: cost(tc)[0], bounds=BOUNDS['wheel_time_constant'],
                                method='bounded', options={'xatol': 1e-4})
            return cost(float(r.x))

        def try_delay(d: int) -> None:
            if 0 <= d <= top and d not in costs:
                costs[d], starts[d] = screen(d)

        for d in range(0, top + 1, s):
            try_delay(d)
        centre = min(costs, key=costs.__getitem__)
        for d in range(centre - s + 1, centre + s):
            try_delay(d)
        centre = min(costs, key=costs.__getitem__)
        fits: dict[int, Any] = {}
        for _ in range(MAX_RESCREENS + 1):
            start = dict(starts[centre], omega_stiction=max(stiction, START['omega_stiction']))
            fits[centre] = self.lsq(names, centre, fixed, np.array([start[n] for n in names]))
            fitted = dict(zip(names, fits[centre].x)).get('omega_stiction', 0.0)
            if fitted <= STICTION_RESCREEN:
                break
            stiction = float(fitted)
            costs.clear()
            for d in range(centre - s, centre + s + 1):
                try_delay(d)
            new = min(costs, key=costs.__getitem__)
            if new == centre or new in fits:
                break
            centre = new
        best = min(fits, key=lambda d: fits[d].cost)
        for d, r in fits.items():
            costs[d] = float(r.cost)
        return best, fits[best], costs

    def fit_at(self, names: list[str], delay: int, fixed: dict[str, float],
               breakaway: bool, top: float, x0: np.ndarray | None = None,
               max_nfev: int = 200) -> tuple[Any, dict[str, float]]:
        """
        Fit ``names`` at ``delay``; with a breakaway, alternate with a scan of its level.

        The response moves with the breakaway level in steps (a breakaway moves by whole
        internal steps): least squares cannot fit it, so it is scanned (21 levels within
        one grid step, ``top`` / :data:`BREAKAWAY_GRID` [rad/s], of the last), then the rest
        fitted again, while the cost falls (at most three times).
        """
        result = self.lsq(names, delay, fixed, x0, max_nfev)
        if not breakaway:
            return result, fixed
        fixed = self.values_of(result.x, names, fixed)
        step = top / BREAKAWAY_GRID
        for _ in range(3):
            s_b = fixed['omega_breakaway']
            levels = np.linspace(max(s_b - step, step / 10.0), s_b + step, 21)
            _, new = min(self.breakaway_costs(fixed, delay, levels), key=lambda c: c[0])
            if new['omega_breakaway'] == s_b:
                break
            again = self.lsq(names, delay, new, None, max_nfev)
            if again.cost >= result.cost:
                break
            result, fixed = again, self.values_of(again.x, names, new)
        return result, fixed

    def local_delay(self, delay: int, result: Any, fixed: dict[str, float],
                    fit: Any) -> tuple[int, Any, dict[str, float]]:
        """
        Move the delay by internal steps while the refit lowers the cost.

        ``fit(delay, fixed, x0) -> (result, fixed)`` fits at a delay from x0 (warm).
        """
        best = (delay, result, fixed)
        for step in (1, -1):
            d, moved = best[0] + step, False
            while 0 <= d <= self.top:
                r, f = fit(d, best[2], best[1].x)
                if r.cost >= best[1].cost:
                    break
                best, moved = (d, r, f), True
                d += step
            if moved:
                break
        return best

    def second_order_start(self, values: dict[str, float], delay: int,
                           linear: Sequence[str]) -> tuple[int, dict[str, float]]:
        """
        Return a delay and values with each axis's (w_n, zeta) the best of a grid.

        A first-order lag fitted to a base that rings takes a longer delay than the base's:
        every whole odometry step up to one past ``delay`` is screened, each with the grid
        (the gains and biases of ``linear`` solved), and the delay of least cost kept.
        """
        s = self.model.substeps
        found: tuple[float, int, dict[str, float]] | None = None
        for d in range(0, min(self.top, delay + s) + 1, s):
            best: dict[str, tuple[float, dict[str, float]]] = {}
            for zeta in GRID_DAMPING:
                for wn in GRID_FREQUENCY:
                    trial = dict(values, wheel_time_constant=0.0, v_natural_frequency=wn,
                                 v_damping=zeta, omega_natural_frequency=wn,
                                 omega_damping=zeta)
                    costs, projected = self.project(trial, d, linear)
                    for axis in ('v', 'omega'):
                        if axis not in best or costs[axis] < best[axis][0]:
                            best[axis] = (costs[axis], projected)
            out = dict(values, wheel_time_constant=0.0)
            for axis in ('v', 'omega'):
                chosen = best[axis][1]
                for name in (f'{axis}_natural_frequency', f'{axis}_damping', f'{axis}_gain',
                             f'{axis}_bias'):
                    out[name] = chosen[name]
            total = best['v'][0] + best['omega'][0]
            if found is None or total < found[0]:
                found = (total, d, out)
        assert found is not None
        return found[1], found[2]

    def breakaway_costs(self, values: dict[str, float], delay: int,
                        levels: Sequence[float]) -> list[tuple[float, dict[str, float]]]:
        """Return (cost, values) of each breakaway level, the omega gain and bias solved."""
        out = []
        for level in levels:
            trial = dict(values, omega_breakaway=float(level),
                         omega_kinetic=min(values['omega_kinetic'], float(level)))
            costs, projected = self.project(trial, delay, ('omega',))
            out.append((costs['v'] + costs['omega'], projected))
        return out

    def breakaway_starts(self, values: dict[str, float], delay: int, top: float
                         ) -> list[tuple[int, dict[str, float]]]:
        """
        Return the starts (delay, values) of a breakaway fit: the best of a grid per delay.

        The grid: levels up to ``top`` [rad/s], kinetic shares of them, slip times
        :data:`SLIP_GRID`, at ``delay`` and one odometry step shorter (a breakaway delays the
        turn as a lag does: the parent's delay can be a step too long for it).
        """
        starts = []
        for d in sorted({delay, max(delay - self.model.substeps, 0)}, reverse=True):
            best: tuple[float, dict[str, float]] | None = None
            for level in np.linspace(top / BREAKAWAY_GRID, top, BREAKAWAY_GRID):
                for share in (0.0, 0.5, 1.0):
                    for slip in SLIP_GRID:
                        trial = dict(values, omega_stiction=0.0,
                                     omega_kinetic=share * float(level), omega_slip_time=slip)
                        cost, projected = self.breakaway_costs(trial, d, [level])[0]
                        if best is None or cost < best[0]:
                            best = (cost, projected)
            assert best is not None
            starts.append((d, best[1]))
        return starts

    def heldout(self, values: dict[str, float], delay: int, outs: Any = None
                ) -> tuple[dict[str, float], float, int]:
        """
        Return the fit % of v and omega on the held-out third, its RSS and size.

        ``outs``: the replay of ``values`` at ``delay`` when the caller has it already.
        """
        outs = self.model.replay(values, delay) if outs is None else outs
        fits, rss, n = {}, 0.0, 0
        for axis, row in (('v', 3), ('omega', 4)):
            y = np.concatenate([yy[m] for yy, m in zip(self.y[axis], self.test)])
            yhat = np.concatenate([smooth(out[row], self.width)[m]
                                   for out, m in zip(outs, self.test)])
            fits[axis] = fit_percent(y, yhat)
            rss += float(np.sum(((yhat - y) / self.scale[axis]) ** 2))
            n += len(y)
        return fits, rss, n


def _at_bound(name: str, value: float, fixed: dict[str, float]) -> float | None:
    """Return the bound a fitted value sits on, or None."""
    lo, hi = BOUNDS[name]
    if name == 'omega_kinetic':
        hi = fixed['omega_breakaway']
    tol = AT_BOUND * X_SCALE.get(name, 0.1)
    if value - lo <= tol:
        return lo
    if hi - value <= tol:
        return hi
    return None


def _judge(fitter: _Fitter, structure: str, names: list[str], delay: int, result: Any,
           fixed: dict[str, float], refit: Any) -> _Fit:
    """
    Intervals of a fit; parameters on a bound or not identifiable are fixed, the rest refit.

    95 %: 1.96 sigma of s^2 (J^T J)^-1 at the optimum. A parameter on a bound of its range
    is fixed there (an active constraint: "at its bound"); one whose interval is wider than
    :data:`IDENTIFIABLE_HALF_WIDTH` is not identifiable: kept neutral, the others refitted
    with ``refit(names, fixed) -> (delay, result)``.
    """
    fixed = dict(fixed)
    warnings: list[str] = []
    not_identifiable: list[str] = []
    at_bound: list[str] = []
    k0 = len(names)
    while True:
        values = fitter.values_of(result.x, names, fixed)
        keep = []
        for i, n in enumerate(names):
            bound = _at_bound(n, values[n], fixed)
            if bound is None:
                keep.append(i)
            else:
                fixed[n] = values[n] = float(bound)
                at_bound.append(n)
        jac = result.jac[:, keep]
        x = result.x[keep]
        names = [names[i] for i in keep]
        fixed.update(values)
        m, k = len(result.fun), len(names)
        s2 = 2.0 * float(result.cost) / max(m - k, 1)
        if k:
            jtj = jac.T @ jac
            cov = np.linalg.pinv(jtj) * s2
            half = Z95 * np.sqrt(np.clip(np.diag(cov), 0.0, None))
            rank_bad = ([n for n, col in zip(names, jac.T) if float(np.linalg.norm(col)) < 1e-9]
                        if np.linalg.matrix_rank(jtj) < k else [])
        else:
            half, rank_bad = np.zeros(0), []
        # a parameter the residuals do not move (a zero column), and that its nearest bound
        # fits as well (the cost within the likelihood ratio's 95 %, 0.5 chi2_95(1) s^2: a
        # lag much shorter than the internal step), sits on that bound
        flat = []
        for n in rank_bad:
            lo, hi = BOUNDS[n]
            bound = lo if values[n] - lo <= hi - values[n] else hi
            if n == 'omega_kinetic':
                continue
            moved = fitter.residuals(dict(values, **{n: bound}), delay)
            if 0.5 * float(moved @ moved) <= float(result.cost) + 0.5 * CHI2_95 * s2:
                flat.append(n)
                fixed[n] = values[n] = float(bound)
                at_bound.append(n)
        if flat:
            keep = [i for i, n in enumerate(names) if n not in flat]
            names = [names[i] for i in keep]
            jac, x, k = jac[:, keep], x[keep], len(keep)
            s2 = 2.0 * float(result.cost) / max(m - k, 1)
            cov = np.linalg.pinv(jac.T @ jac) * s2 if k else np.zeros((0, 0))
            half = Z95 * np.sqrt(np.clip(np.diag(cov), 0.0, None))
            rank_bad = [n for n in rank_bad if n not in flat]
        wide = [n for n, hw in zip(names, half)
                if n in rank_bad or not math.isfinite(hw) or hw > IDENTIFIABLE_HALF_WIDTH[n]]
        if not wide:
            break
        if len(names) == 1:   # the last one is kept, wide as it is
            warnings.append(f'base.{names[0]} is poorly determined by this log (95 % interval '
                            f'+-{half[0]:.3g})')
            break
        worst = max(wide, key=lambda n: half[names.index(n)] / IDENTIFIABLE_HALF_WIDTH[n])
        warnings.append(f'base.{worst} is not identifiable from this log (95 % interval '
                        f'+-{half[names.index(worst)]:.3g}): kept at {NEUTRAL[worst]:g}')
        not_identifiable.append(worst)
        names.remove(worst)
        fixed[worst] = NEUTRAL[worst]
        delay, result = refit(names, fixed)
    intervals = {f'base.{n}': [float(x[i] - half[i]), float(x[i] + half[i])]
                 for i, n in enumerate(names)}
    fit = _Fit(structure, delay, dict(fixed), intervals, warnings, not_identifiable, at_bound,
               k0 + 1)
    fit.values['_s2'] = s2
    return fit


def _breakaway_interval(fitter: _Fitter, fit: _Fit, top: float) -> None:
    """
    Add the 95 % interval of omega_breakaway: where the cost stays within chi2 s^2 / 2.

    The response moves with the breakaway level only when a breakaway moves by an internal
    step (a staircase): the interval is that of the likelihood ratio, the levels whose cost
    (the omega gain and bias solved again) is within 0.5 chi2_95(1) s^2 of the least,
    scanned in steps of ``top`` / 400 [rad/s].
    """
    values = {k: v for k, v in fit.values.items() if not k.startswith('_')}
    s_b = values['omega_breakaway']
    step = top / 400.0
    limit = None
    ends = []
    for direction in (-1.0, 1.0):
        level, edge = s_b, s_b
        for _ in range(60):
            level = level + direction * step
            if level <= 0.0 or level > BOUNDS['omega_breakaway'][1]:
                break
            cost = fitter.breakaway_costs(values, fit.delay, [level])[0][0]
            if limit is None:
                base = fitter.breakaway_costs(values, fit.delay, [s_b])[0][0]
                limit = base + 0.5 * CHI2_95 * fit.values['_s2']
            if cost > limit:
                break
            edge = level
        ends.append(edge)
    fit.intervals['base.omega_breakaway'] = [max(ends[0] - step, 0.0), ends[1] + step]


def _score(fitter: _Fitter, fit: _Fit) -> None:
    """Set a fit's held-out fits, BIC and interval inflation, from one replay of it."""
    values = {k: v for k, v in fit.values.items() if not k.startswith('_')}
    outs = fitter.model.replay(values, fit.delay)
    fit.fits, rss, n = fitter.heldout(values, fit.delay, outs)
    fit.bic = n * math.log(max(rss / n, RESOLUTION ** 2)) + fit.parameters * math.log(n)
    fit.inflation = _correlation_factor(fitter, outs)


def _correlation_factor(fitter: _Fitter, outs: Any) -> float:
    """
    Return sqrt(2 T / dt) (at least 1): how much the residuals' correlation widens intervals.

    The intervals of :func:`_judge` take the residuals as independent samples; residuals
    correlated over an integral time T (a contact's jitter, the model's error on a transient)
    hold about dt / (2 T) as many independent ones, and the standard errors grow by the
    square root of that (T of the training residuals of v and omega, pooled as in
    :func:`residual_noise`); ``outs`` is the fit's replay (``_Model.replay``).
    """
    parts = []
    for out, m, yv, yw in zip(outs, fitter.train, fitter.y['v'], fitter.y['omega']):
        for row, y in ((3, yv), (4, yw)):
            part = (smooth(out[row], fitter.width) - y)[m]
            if len(part) > 2:
                parts.append(part / max(float(np.std(part)), 1e-12))
    if not parts:
        return 1.0
    t_int = _noise_of(parts, fitter.model.dt, '').correlation_s
    return math.sqrt(max(2.0 * t_int / fitter.model.dt, 1.0))


def _significant(fit: _Fit) -> bool:
    """
    Return False when every parameter of one of a structure's nested features is null at 95 %.

    A structure nests each structure without one of its features (the drift, the breakaway
    level, the turn lag: it is that structure at their neutral value). Where the parameters
    a feature adds each have an interval that holds their neutral value (widened by the
    residuals' correlation), or sit neutral as not identifiable, the structure explains
    nothing the one without the feature does not: its better held-out fit is the other
    parameters found again by another start, and it is not chosen (a likelihood-ratio view
    of the nesting). A second order is not a first order at any natural frequency: it is
    not a nested feature. Nor is the breakaway judged here: its level has no interval yet
    (it is scanned; its interval is computed for the chosen structure), so it counts as found.
    """
    flags = STRUCTURES[fit.structure]
    for on, added in ((flags[2], DRIFT), (flags[3], TURN_LAG)):
        if on and all(_null(fit, n) for n in added):
            return False
    return True


def _null(fit: _Fit, name: str) -> bool:
    """Return True when parameter ``name`` of a fit is neutral or its interval holds neutral."""
    if name in fit.not_identifiable:
        return True
    if name in fit.at_bound and fit.values.get(name) == NEUTRAL[name]:
        return True   # fixed on the bound that is its neutral value (a turn lag of 0)
    interval = fit.intervals.get(f'base.{name}')
    if interval is None:
        return False
    centre, half = 0.5 * (interval[0] + interval[1]), 0.5 * (interval[1] - interval[0])
    return abs(centre - NEUTRAL[name]) <= half * fit.inflation


def command_feedback(log: VelocityLog, lags: int = FEEDBACK_LAGS) -> tuple[float, float]:
    """
    Share of each command's changes explained by the past odometry beyond its own past.

    For u = v_cmd, omega_cmd: the change du_k = u_{k+1} - u_k regressed by least squares on
    u_k and du_{k-1} .. du_{k-lags} (the command's own past), then on those and the odometry
    v, omega and their changes at k+1-lags .. k+1 (what a controller computing u_{k+1} has
    read). Return 1 - (residual of the second) / (residual of the first), per command: near
    0 when the odometry tells nothing the command's history does not (an open-loop
    excitation), large when the command answers it (a feedback loop). Granger's test of
    causality, read as a share rather than a p-value (every log is long enough for that to
    be significant).
    """
    n = len(log.t)
    if n < 4 * lags + 8:
        return 0.0, 0.0
    odo = [np.asarray(log.v, float), np.asarray(log.omega, float)]
    odo += [np.diff(a, prepend=a[0]) for a in odo[:2]]
    out = []
    for u in (np.asarray(log.v_cmd, float), np.asarray(log.omega_cmd, float)):
        du = np.diff(u)                        # du[k] = u[k+1] - u[k], k = 0 .. n-2
        ks = np.arange(lags, n - 1)
        own = [u[ks], np.ones(len(ks))] + [du[ks - i] for i in range(1, lags + 1)]
        fed = [a[ks + 1 - i] for a in odo for i in range(lags)]
        target = du[ks]
        base = np.column_stack(own)
        full = np.column_stack(own + fed)
        r1 = target - base @ np.linalg.lstsq(base, target, rcond=None)[0]
        r2 = target - full @ np.linalg.lstsq(full, target, rcond=None)[0]
        e1 = float(r1 @ r1)
        out.append(0.0 if not e1 > 1e-12 * max(float(target @ target), 1e-300)
                   else max(0.0, 1.0 - float(r2 @ r2) / e1))
    return out[0], out[1]


def _closed_loop(logs: Sequence[VelocityLog]) -> str:
    """Return why the logs look closed loop (a controller's topic, feedback), or ''."""
    for log in logs:
        found = [t for t in log.topics if t in CLOSED_LOOP_TOPICS
                 or t.endswith('_controller/state')]
        if found:
            return f'{log.name} has {", ".join(sorted(found))}'
    for log in logs:
        shares = command_feedback(log)
        if max(shares) >= CLOSED_LOOP_SHARE:
            return (f'its commands follow the odometry: in {log.name} the past odometry '
                    f'explains {100 * shares[0]:.0f} % of the changes of v_cmd and '
                    f'{100 * shares[1]:.0f} % of omega_cmd beyond their own past (an '
                    f'excitation: under {100 * CLOSED_LOOP_SHARE:.0f} %)')
    return ''


# The fit of one structure in a forked worker of _fit_structures (set before the fork).
_FIT_ONE: Any = None


def _fit_task(name: str, parent: _Fit | None) -> _Fit:
    """Fit structure ``name`` from its parent's fit in a worker (:func:`_fit_structures`)."""
    return _FIT_ONE(name, parent)


def _fit_structures(order: Sequence[str], fit_one: Any, jobs: int | None) -> dict[str, _Fit]:
    """
    Fit the structures ``order`` (parents first), each from its parent's fit: name -> fit.

    The first (``first_order``) is fitted here; then each structure whose parent is fitted
    goes to one of ``jobs`` forked workers (None: one per CPU), so that the two subtrees of
    :data:`PARENT` are fitted side by side. The fits are those of one process (a fit
    depends only on its parent's); a single chain (``--model``) stays in this process.
    """
    import os
    global _FIT_ONE
    fits: dict[str, _Fit] = {}
    pending = list(order)
    if pending and pending[0] not in PARENT:
        fits[pending[0]] = fit_one(pending[0], None)
        pending.pop(0)
    import multiprocessing
    jobs = (os.cpu_count() or 1) if jobs is None else max(1, int(jobs))
    ready_at_once = sum(1 for n in pending if PARENT[n] in fits)
    if jobs < 2 or ready_at_once < 2 or multiprocessing.current_process().daemon:
        # (a pool's own worker may not fork workers of its own)
        for name in pending:
            fits[name] = fit_one(name, fits[PARENT[name]])
        return fits
    from concurrent import futures
    _FIT_ONE = fit_one
    try:
        # a worker that dies breaks the pool (BrokenProcessPool), never leaves this waiting
        with futures.ProcessPoolExecutor(min(jobs, len(pending)),
                                         mp_context=multiprocessing.get_context('fork'),
                                         initializer=worker_defaults) as pool:
            running: set[Any] = set()
            while pending or running:
                for name in [n for n in pending if PARENT[n] in fits]:
                    pending.remove(name)
                    running.add(pool.submit(_fit_task, name, fits[PARENT[name]]))
                done, running = futures.wait(running, return_when=futures.FIRST_COMPLETED)
                for future in done:
                    fit = future.result()
                    fits[fit.structure] = fit
    finally:
        _FIT_ONE = None
    return {name: fits[name] for name in order}


def identify(logs: Sequence[VelocityLog], config: Config,
             max_delay_s: float = MAX_DELAY_S, model: str | None = None,
             jobs: int | None = None) -> Identification:
    """
    Fit the velocity base of ``config`` to the logs; return an :class:`Identification`.

    ``config`` gives what is not fitted: the base's speed limiter, slips, robot geometry,
    ``plant.substeps`` (the delay's resolution) and ``base.odometry`` (what ``/odom``
    reports). The logs must share one odometry period. Every structure of
    :data:`STRUCTURES` is fitted (with wheel odometry: :data:`WHEEL_STRUCTURES`) and the one
    of least BIC on the held-out third chosen; ``model`` forces one. ``jobs``: processes
    the structures are fitted in (None: one per CPU; the same fits with any number).
    """
    logs = list(logs)
    dts = [log.dt for log in logs]
    dt = float(np.median(dts))
    if any(abs(d - dt) > 1e-3 * dt for d in dts):
        raise IdentificationError('the logs have different odometry periods: '
                                  + ', '.join(f'{d:.4g} s' for d in dts))
    check_excitation(logs, config)
    config = config.with_values(plant__model='velocity', scenario__dt=dt)
    truth = config.base.odometry == 'truth'
    candidates = list(STRUCTURES) if truth else list(WHEEL_STRUCTURES)
    if model is not None and model not in candidates:
        why = ('' if model not in STRUCTURES else
               ': wheel odometry (base.odometry: encoders) sees only the wheels\' dynamics')
        raise IdentificationError(f'--model {model}: expected one of '
                                  f'{", ".join(candidates)}{why}')
    base_model = _Model(config, logs, dt)
    warnings: list[str] = []
    jitter = max(float(np.max(np.abs(np.diff(log.t) - dt))) for log in logs)
    if jitter > 0.2 * dt:
        warnings.append(f'the odometry period varies by up to {jitter * 1e3:.3g} ms around '
                        f'{dt * 1e3:.3g} ms; the model steps at the median')
    closed = _closed_loop(logs)
    if closed:
        warnings.append(f'this log looks closed loop ({closed}): the commands answer the '
                        'odometry, so an open-loop model fitted to it can be biased (a delay '
                        "or lag that is the loop's own oscillation); run the excitation node "
                        'for an identification log (doc/identify.md)')
    train, test = _masks(logs, dt)
    width = 1 if truth else max(int(round(ENCODER_SMOOTH_S / dt)), 1)
    fitter = _Fitter(base_model, logs, train, test, width, max_delay_s)
    hidden: list[str] = []
    if not truth:
        # the wheels' odometry reports what the wheels do, not what the ground does
        hidden = ['v_gain', 'omega_gain', 'v_bias', 'omega_bias', 'omega_stiction']
        warnings.append('/odom is wheel odometry (base.odometry: encoders): v_gain, omega_gain, '
                        'the biases, omega_stiction and icr_offset act on the ground, not on '
                        'the wheels, and are not identifiable from it (kept neutral); record a '
                        'localisation as /odom and set base.odometry: truth')
    wanted = candidates if model is None else _lineage(model)
    cmd = np.concatenate([np.clip(np.abs(log.omega_cmd), 0.0, config.base.omega_max)
                          for log in logs])
    top_break = min(BREAKAWAY_SHARE * float(np.percentile(cmd, 95)),
                    BOUNDS['omega_breakaway'][1])

    def fit_structure(name: str, parent: _Fit | None) -> _Fit:
        """Fit one structure from its parent's fit (None: first_order)."""
        names = [n for n in structure_parameters(name) if n not in hidden]
        second, breakaway, drift, turn = STRUCTURES[name]
        linear = ('omega',) if drift else ('v', 'omega')
        if 'v_gain' not in names:
            linear = ()
        if name == 'first_order':
            fixed = dict(NEUTRAL)

            def refit(free: list[str], fixed: dict[str, float]) -> tuple[int, Any]:
                d, r, _ = fitter.first_order(free, fixed)
                return d, r

            delay, result, costs = fitter.first_order(names, fixed)
        else:
            assert parent is not None
            fixed = {k: v for k, v in parent.values.items() if not k.startswith('_')}
            fixed.update({n: NEUTRAL[n] for n in parent.not_identifiable})
            delay = parent.delay
            if turn and not STRUCTURES[PARENT[name]][3]:
                fixed['v_lag_per_turn'] = START['v_lag_per_turn']
            if second and not STRUCTURES[PARENT[name]][0]:
                delay, fixed = fitter.second_order_start(fixed, delay, linear)
            starts = [(delay, fixed)]
            if breakaway and not STRUCTURES[PARENT[name]][1]:
                starts = fitter.breakaway_starts(fixed, delay, top_break)
            lsq_names = [n for n in names if n != 'omega_breakaway']

            def fit_at(d: int, fixed: dict[str, float], x0: np.ndarray | None = None,
                       lsq_names: list[str] = lsq_names, breakaway: bool = breakaway
                       ) -> tuple[Any, dict[str, float]]:
                return fitter.fit_at(lsq_names, d, fixed, breakaway, top_break, x0,
                                     60 if x0 is not None else 200)

            # each start fitted, the delay of the best then moved while that lowers the cost
            found = [(d0, *fit_at(d0, start)) for d0, start in starts]
            delay, result, fixed = min(found, key=lambda f: f[1].cost)
            delay, result, fixed = fitter.local_delay(delay, result, fixed, fit_at)
            names = lsq_names
            costs = {}

            def refit(free: list[str], fixed: dict[str, float], delay: int = delay
                      ) -> tuple[int, Any]:
                return delay, fitter.lsq(free, delay, fixed)

        fit = _judge(fitter, name, list(names), delay, result, fixed, refit)
        if breakaway:
            fit.parameters += 1
        fit.costs = costs
        _score(fitter, fit)
        return fit

    fits = _fit_structures([n for n in STRUCTURES if n in wanted], fit_structure, jobs)
    # a child that only adds the drift must not fit its parent's parameters better than the
    # parent did (the breakaway level's staircase has local minima): the parent is refitted
    # from the child's values without the drift, and kept if that is better
    for name, (second, breakaway, drift, _) in STRUCTURES.items():
        parent = PARENT.get(name)
        if not (drift and breakaway and parent in fits and name in fits) or STRUCTURES[
                parent][2] or STRUCTURES[parent][:2] != (second, breakaway):
            continue
        old = fits[parent]
        start = {k: v for k, v in fits[name].values.items() if not k.startswith('_')}
        start.update(drift_x=0.0, drift_y=0.0)
        free = [n for n in structure_parameters(parent)
                if n not in hidden and n != 'omega_breakaway' and n not in old.at_bound
                and n not in old.not_identifiable]
        result, start = fitter.fit_at(free, fits[name].delay, start, True, top_break)
        if 2.0 * result.cost < old.values['_s2'] * max(len(result.fun) - len(free), 1):
            fit = _judge(fitter, parent, free, fits[name].delay, result, start,
                         lambda f, x, d=fits[name].delay: (d, fitter.lsq(f, d, x)))
            fit.parameters, fit.costs = old.parameters, old.costs
            _score(fitter, fit)
            fits[parent] = fit
    eligible = [f for f in fits.values() if _significant(f)] or list(fits.values())
    chosen = fits[model] if model is not None else min(eligible, key=lambda f: f.bic)
    if STRUCTURES[chosen.structure][1]:
        _breakaway_interval(fitter, chosen, top_break)
    values = {k: v for k, v in chosen.values.items() if not k.startswith('_')}
    warnings.extend(chosen.warnings)
    not_identifiable = hidden + chosen.not_identifiable
    # 95 % for the residuals as they are: correlated over T, they hold about dt / (2 T) as
    # many independent samples as the covariance assumes (a contact's jitter); each interval
    # is widened about the value by sqrt(2 T / dt), the factor _significant judged with
    intervals = {key: _widened(lo, hi, values[key[len('base.'):]], chosen.inflation,
                               BOUNDS[key[len('base.'):]])
                 for key, (lo, hi) in chosen.intervals.items()}
    delay = chosen.delay
    # the delay: to the resolution h of the search
    total = delay * base_model.h
    delay_steps = int(delay // base_model.substeps)
    rest = (delay - delay_steps * base_model.substeps) * base_model.h
    intervals['base.delay'] = [max(rest - 0.5 * base_model.h, 0.0), rest + 0.5 * base_model.h]
    drift = (values['drift_x'], values['drift_y'])
    icr, icr_half, why = (_icr_offset(logs, train, drift) if truth else
                          (None, math.inf, None))
    if icr is not None and icr_half > IDENTIFIABLE_HALF_WIDTH['icr_offset']:
        why = f'base.icr_offset is not identifiable from this log (95 % interval +-{icr_half:.3g})'
        icr = None
    if why is not None:
        warnings.append(why)
    if icr is None:
        icr = 0.0
        not_identifiable.append('icr_offset')
    else:
        icr = float(np.clip(icr, -1.0, 1.0))
        intervals['base.icr_offset'] = [icr - icr_half, icr + icr_half]
    parameters = {'base.delay_steps': delay_steps, 'base.delay': rest,
                  **{f'base.{n}': values[n] for n in ALL_FITTED}, 'base.icr_offset': icr}
    outs = base_model.replay(dict(values, icr_offset=icr), delay, pose=True)
    for axis in ('v', 'omega'):
        if chosen.fits[axis] < FIT_WARNING_PERCENT:
            warnings.append(f'fit of {axis} on the held-out last third is '
                            f'{chosen.fits[axis]:.1f} % (< {FIT_WARNING_PERCENT:g} %): the '
                            'model does not represent this base well (a dynamic it lacks, '
                            'noise, or an unmodelled disturbance); the file is written all '
                            'the same')
    identified = config.with_values(**{k.replace('.', '__'): v for k, v in parameters.items()})
    predicted = [{'v': out[3], 'omega': out[4], 'x': out[0], 'y': out[1], 'theta': out[2]}
                 for out in outs]
    comparison = [{'structure': f.structure, 'parameters': f.parameters,
                   'fit_percent_v': f.fits['v'], 'fit_percent_omega': f.fits['omega'],
                   'bic': f.bic, 'significant': _significant(f), 'chosen': f is chosen}
                  for f in fits.values()]
    first = fits.get('first_order')
    use = [a | b for a, b in zip(train, test)]
    residual = residual_noise(logs, predicted, use, test, fitter.scale, width)
    return Identification(parameters, intervals, chosen.fits['v'], chosen.fits['omega'],
                          int(sum(len(log.t) for log in logs)), warnings,
                          _observed(logs, dt), total, dt, base_model.substeps, identified,
                          logs, predicted, first.costs if first else {}, not_identifiable,
                          chosen.structure, comparison, list(chosen.at_bound), closed,
                          residual, chosen.inflation)


def _widened(lo: float, hi: float, value: float, factor: float,
             bounds: tuple[float, float]) -> list[float]:
    """Return [lo, hi] widened about ``value`` by ``factor``, within the parameter's bounds."""
    return [max(value - factor * (value - lo), bounds[0]),
            min(value + factor * (hi - value), bounds[1])]
