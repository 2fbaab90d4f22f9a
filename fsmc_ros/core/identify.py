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
  neutral value, the others refitted, and a warning says so;
* ``icr_offset`` from the pose (a true-pose odometry only: wheel odometry has no sideways
  motion): the body-frame lateral displacement per step is -icr_offset dtheta;
* the fit of each axis, 100 (1 - ||y - yhat|| / ||y - mean(y)||), on the held-out last third.

Pure numpy/scipy (numba through the kernel): no ROS.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any
from collections.abc import Sequence

import numpy as np

from fsmc_ros.core import compiled, kernel
from fsmc_ros.core.base import base_coefficients, COEFFICIENTS, SKID_FIELDS
from fsmc_ros.core.params import Config, ConfigError


# The parameters fitted by least squares, in order, with their start values and bounds.
FITTED = ('wheel_time_constant', 'v_gain', 'omega_gain', 'v_bias', 'omega_bias',
          'omega_stiction')
START = {'wheel_time_constant': 0.05, 'v_gain': 1.0, 'omega_gain': 1.0, 'v_bias': 0.0,
         'omega_bias': 0.0, 'omega_stiction': 0.0}
NEUTRAL = {'wheel_time_constant': 0.0, 'v_gain': 1.0, 'omega_gain': 1.0, 'v_bias': 0.0,
           'omega_bias': 0.0, 'omega_stiction': 0.0, 'icr_offset': 0.0}
BOUNDS = {'wheel_time_constant': (0.0, 2.0), 'v_gain': (0.1, 2.0), 'omega_gain': (0.1, 2.0),
          'v_bias': (-1.0, 1.0), 'omega_bias': (-2.0, 2.0), 'omega_stiction': (0.0, 2.0)}
# A 95 % interval half as wide as this [unit of the parameter] says the log does not
# determine the parameter.
IDENTIFIABLE_HALF_WIDTH = {'wheel_time_constant': 0.5, 'v_gain': 0.25, 'omega_gain': 0.25,
                           'v_bias': 0.1, 'omega_bias': 0.2, 'omega_stiction': 0.1,
                           'icr_offset': 0.1}
Z95 = 1.959963984540054   # two-sided 95 % of the normal distribution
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
    delay candidate (internal steps -> cost).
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
                    'not_identifiable': list(self.not_identifiable)})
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

    def coefficients(self, values: dict[str, float], delay: int) -> np.ndarray:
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
        return coef

    def replay(self, values: dict[str, float], delay: int) -> list[np.ndarray]:
        """Return each log's replayed odometry, rows x, y, theta, v, omega."""
        coef = self.coefficients(values, delay)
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


def _icr_offset(logs: Sequence[VelocityLog], train: Sequence[np.ndarray]
                ) -> tuple[float | None, float, str | None]:
    """
    Return icr_offset [m] and its 95 % half width from the pose, or (None, inf, why not).

    Per step, the displacement across the heading (body y) is -icr_offset dtheta for the
    model's sideways slide v_y = -icr_offset omega (least squares over the training steps).
    """
    lat, dth = [], []
    for log, use in zip(logs, train):
        th = np.unwrap(log.theta)
        mid = 0.5 * (th[1:] + th[:-1])
        dx, dy = np.diff(log.x), np.diff(log.y)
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
              **{name: float(getattr(b, name)) for name in SKID_FIELDS}}
    out = model.replay(values, delay_substeps(b, config.plant, dt))[0]
    keep = np.ones(len(log.t), bool) if log.exclude is None else ~log.exclude
    width = 1 if b.odometry == 'truth' else max(int(round(ENCODER_SMOOTH_S / dt)), 1)
    fits = [fit_percent(smooth(y, width)[keep], smooth(p, width)[keep])
            for y, p in ((log.v, out[3]), (log.omega, out[4]))]
    predicted = dict(zip(('x', 'y', 'theta', 'v', 'omega'), out))
    return {'predicted': predicted, 'fit_percent_v': fits[0], 'fit_percent_omega': fits[1],
            'samples': int(keep.sum())}


def identify(logs: Sequence[VelocityLog], config: Config,
             max_delay_s: float = MAX_DELAY_S) -> Identification:
    """
    Fit the velocity base of ``config`` to the logs; return an :class:`Identification`.

    ``config`` gives what is not fitted: the base's speed limiter, slips, robot geometry,
    ``plant.substeps`` (the delay's resolution) and ``base.odometry`` (what ``/odom``
    reports). The logs must share one odometry period.
    """
    from scipy.optimize import least_squares, minimize_scalar
    logs = list(logs)
    dts = [log.dt for log in logs]
    dt = float(np.median(dts))
    if any(abs(d - dt) > 1e-3 * dt for d in dts):
        raise IdentificationError('the logs have different odometry periods: '
                                  + ', '.join(f'{d:.4g} s' for d in dts))
    check_excitation(logs, config)
    config = config.with_values(plant__model='velocity', scenario__dt=dt)
    model = _Model(config, logs, dt)
    warnings: list[str] = []
    jitter = max(float(np.max(np.abs(np.diff(log.t) - dt))) for log in logs)
    if jitter > 0.2 * dt:
        warnings.append(f'the odometry period varies by up to {jitter * 1e3:.3g} ms around '
                        f'{dt * 1e3:.3g} ms; the model steps at the median')
    train, test = _masks(logs, dt)
    y_v = [log.v for log in logs]
    y_w = [log.omega for log in logs]
    tv = np.concatenate([y[m] for y, m in zip(y_v, train)])
    tw = np.concatenate([y[m] for y, m in zip(y_w, train)])
    scale_v = max(float(np.std(tv)), 1e-3)
    scale_w = max(float(np.std(tw)), 1e-3)
    truth = config.base.odometry == 'truth'
    # wheel odometry: each velocity is a difference of quantized angles, whose error is as
    # large as the signal at small speeds; measured and predicted are compared after the
    # same moving average (ENCODER_SMOOTH_S), which leaves the model's response comparable
    width = 1 if truth else max(int(round(ENCODER_SMOOTH_S / dt)), 1)
    y_v = [smooth(y, width) for y in y_v]
    y_w = [smooth(y, width) for y in y_w]
    free = list(FITTED)
    fixed = dict(NEUTRAL)
    not_identifiable: list[str] = []
    if not truth:
        # the wheels' odometry reports what the wheels do, not what the ground does
        for name in ('v_gain', 'omega_gain', 'v_bias', 'omega_bias', 'omega_stiction'):
            free.remove(name)
            not_identifiable.append(name)
        warnings.append('/odom is wheel odometry (base.odometry: encoders): v_gain, omega_gain, '
                        'the biases, omega_stiction and icr_offset act on the ground, not on '
                        'the wheels, and are not identifiable from it (kept neutral); record a '
                        'localisation as /odom and set base.odometry: truth')

    def values_of(p: np.ndarray, names: list[str]) -> dict[str, float]:
        values = dict(fixed)
        values.update(dict(zip(names, (float(x) for x in p))))
        return values

    def residuals(p: np.ndarray, names: list[str], delay: int) -> np.ndarray:
        outs = model.replay(values_of(p, names), delay)
        parts = []
        for out, m, yv, yw in zip(outs, train, y_v, y_w):
            parts.append((smooth(out[3], width)[m] - yv[m]) / scale_v)
            parts.append((smooth(out[4], width)[m] - yw[m]) / scale_w)
        return np.concatenate(parts)

    def fit(names: list[str], delay: int, x0: np.ndarray) -> Any:
        lo = np.array([BOUNDS[n][0] for n in names])
        hi = np.array([BOUNDS[n][1] for n in names])
        x0 = np.clip(x0, lo + 1e-9, hi - 1e-9)
        return least_squares(residuals, x0, bounds=(lo, hi), args=(names, delay),
                             x_scale=np.array([0.05 if n == 'wheel_time_constant' else 0.1
                                               for n in names]),
                             method='trf', xtol=1e-8, ftol=1e-8, max_nfev=200)

    def screen(delay: int, names: list[str], stiction: float) -> tuple[float, dict[str, float]]:
        # the cost of a delay with the lag searched (bounded scalar minimization) and the
        # gains and biases, in which the replayed response is affine, solved for exactly
        linear = 'v_gain' in names
        neutral = dict(fixed, omega_stiction=stiction)

        def project(tc: float) -> tuple[float, dict[str, float]]:
            values = dict(neutral, wheel_time_constant=tc)
            if linear:
                values.update(v_gain=1.0, omega_gain=1.0, v_bias=0.0, omega_bias=0.0)
            outs = model.replay(values, delay)
            cost = 0.0
            for axis, row, ys, sc in (('v', 3, y_v, scale_v), ('omega', 4, y_w, scale_w)):
                u = np.concatenate([smooth(out[row], width)[m] for out, m in zip(outs, train)])
                y = np.concatenate([yy[m] for yy, m in zip(ys, train)])
                if linear:
                    a = np.column_stack([u, np.ones_like(u)])
                    g, b = np.linalg.lstsq(a, y, rcond=None)[0]
                    lo, hi = BOUNDS[f'{axis}_gain']
                    values[f'{axis}_gain'] = float(np.clip(g, lo, hi))
                    values[f'{axis}_bias'] = float(np.clip(b, *BOUNDS[f'{axis}_bias']))
                    u = values[f'{axis}_gain'] * u + values[f'{axis}_bias']
                cost += float(np.sum(((u - y) / sc) ** 2))
            return 0.5 * cost, values

        if 'wheel_time_constant' not in names:
            return project(fixed['wheel_time_constant'])
        r = minimize_scalar(lambda tc: project(tc)[0], bounds=BOUNDS['wheel_time_constant'],
                            method='bounded', options={'xatol': 1e-4})
        return project(float(r.x))

    def search(names: list[str]) -> tuple[int, Any, dict[int, float]]:
        # whole odometry steps, then every internal step within one step of the best,
        # screened; a full least-squares fit at the best; with a turn deadband fitted, the
        # steps within one odometry step are screened again with it, until the best delay
        # stays (the deadband is what the screening leaves out)
        s = model.substeps
        top = max(1, int(round(max_delay_s / model.h)))
        costs: dict[int, float] = {}
        starts: dict[int, dict[str, float]] = {}
        stiction = 0.0

        def try_delay(d: int) -> None:
            if 0 <= d <= top and d not in costs:
                costs[d], starts[d] = screen(d, names, stiction)

        for d in range(0, top + 1, s):
            try_delay(d)
        centre = min(costs, key=costs.__getitem__)
        for d in range(centre - s + 1, centre + s):
            try_delay(d)
        centre = min(costs, key=costs.__getitem__)
        fits: dict[int, Any] = {}
        for _ in range(MAX_RESCREENS + 1):
            start = dict(starts[centre], omega_stiction=max(stiction, START['omega_stiction']))
            fits[centre] = fit(names, centre, np.array([start[n] for n in names]))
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

    names = list(free)
    while True:
        delay, result, costs = search(names)
        m, k = len(result.fun), len(names)
        s2 = 2.0 * float(result.cost) / max(m - k, 1)
        jtj = result.jac.T @ result.jac
        cov = np.linalg.pinv(jtj) * s2
        half = Z95 * np.sqrt(np.clip(np.diag(cov), 0.0, None))
        if np.linalg.matrix_rank(jtj) < k:
            rank_bad = [n for n, col in zip(names, result.jac.T)
                        if float(np.linalg.norm(col)) < 1e-9]
        else:
            rank_bad = []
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
    values = values_of(result.x, names)
    intervals = {f'base.{n}': [float(result.x[i] - half[i]), float(result.x[i] + half[i])]
                 for i, n in enumerate(names)}
    # the delay: to the resolution h of the search
    total = delay * model.h
    delay_steps = int(delay // model.substeps)
    rest = (delay - delay_steps * model.substeps) * model.h
    intervals['base.delay'] = [max(rest - 0.5 * model.h, 0.0), rest + 0.5 * model.h]
    icr, icr_half, why = (_icr_offset(logs, train) if truth else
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
                  **{f'base.{n}': values[n] for n in FITTED}, 'base.icr_offset': icr}
    outs = model.replay(dict(values, icr_offset=icr), delay)
    fits = {}
    for axis, row, ys in (('v', 3, y_v), ('omega', 4, y_w)):
        y = np.concatenate([yy[m] for yy, m in zip(ys, test)])
        yhat = np.concatenate([smooth(out[row], width)[m] for out, m in zip(outs, test)])
        fits[axis] = fit_percent(y, yhat)
        if fits[axis] < FIT_WARNING_PERCENT:
            warnings.append(f'fit of {axis} on the held-out last third is {fits[axis]:.1f} % '
                            f'(< {FIT_WARNING_PERCENT:g} %): the model does not represent this '
                            'base well (a dynamic it lacks, noise, or an unmodelled '
                            'disturbance); the file is written all the same')
    identified = config.with_values(**{k.replace('.', '__'): v for k, v in parameters.items()})
    predicted = [{'v': out[3], 'omega': out[4], 'x': out[0], 'y': out[1], 'theta': out[2]}
                 for out in outs]
    return Identification(parameters, intervals, fits['v'], fits['omega'],
                          int(sum(len(log.t) for log in logs)), warnings,
                          _observed(logs, dt), total, dt, model.substeps, identified, logs,
                          predicted, costs, not_identifiable)
