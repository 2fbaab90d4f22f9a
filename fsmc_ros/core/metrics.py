"""
The one metrics module: Table 1 of the paper (eq. 62) and further measures of a run.

Used alike by ``fsmc sim``, ``fsmc analyze``, the study and the tests. Inputs are the time
series of a run as a mapping of arrays (``t``, ``x_e``, ``y_e``, ``theta_e``, ``tau_r``,
``tau_l``, ``v_c``, ``omega_c``); outputs a flat dict with the keys of :data:`DEFINITIONS`.

Chattering measures, for a series u sampled at t_0 < ... < t_N (uniform step h):

- total variation per second, TV(u) / T = sum_k |u_{k+1} - u_k| / (t_N - t_0);
- high-frequency share: with U(f) the one-sided discrete Fourier transform of u minus its
  mean, sum_{f > f_c} |U(f)|^2 / sum_{f > 0} |U(f)|^2 (0 for a constant series), f_c
  configurable (:data:`CHATTER_FREQUENCY_HZ` by default). For tau both wheels are pooled:
  the variations and the spectral energies of tau_r and tau_l are summed.
"""

from __future__ import annotations

import math
from typing import Any
from collections.abc import Mapping, Sequence

import numpy as np

from fsmc_ros.core.metric_passes import (
    ERROR_SLOTS, MAX_POS, MAX_POS_AFTER_SETTLE, POS_FINITE, POS_FIRST, POS_LAST, SETTLE_AFTER,
    SETTLE_AFTER_THETA, SETTLE_BEFORE, SETTLE_BEFORE_THETA, SUM_ABS_THETA_E, SUM_ABS_XE,
    SUM_ABS_YE, SUM_POS2)

THETA_THRESHOLD = 0.05  # [rad] threshold of the heading convergence times
# A run has diverged when its final position error exceeds this many times the larger of
# its initial error and DIVERGENCE_FLOOR, or when a value is not finite.
DIVERGENCE_FACTOR = 10.0
DIVERGENCE_FLOOR = 0.1  # [m]
CHATTER_FREQUENCY_HZ = 5.0  # [Hz] default cut-off of the high-frequency energy share
STEADY_WINDOW_S = 10.0  # [s] window of steady_position_error (at most a quarter of the run)

DEFINITIONS: dict[str, str] = {
    'convergence_time_before_s':
        'first time t_c < t_d after which |(x_e, y_e)| < threshold until t_d (the '
        'disturbance start); null if never',
    'convergence_time_after_s':
        'first time t >= t_d after which |(x_e, y_e)| < threshold until the end of the run '
        '(absolute time, like Table 1); null if never',
    'convergence_time_before_theta_s':
        'as convergence_time_before_s, on |theta_e| < 0.05 rad',
    'convergence_time_after_theta_s':
        'as convergence_time_after_s, on |theta_e| < 0.05 rad',
    'mean_abs_xe': 'mean of |x_e| over all N samples, eq. (62) [m]',
    'mean_abs_ye': 'mean of |y_e| over all N samples, eq. (62) [m]',
    'mean_abs_theta_e': 'mean of |theta_e| over all N samples, eq. (62) [rad]',
    'rms_position_error': 'sqrt(mean(x_e^2 + y_e^2)) over all samples [m]',
    'max_position_error': 'max |(x_e, y_e)| over all samples [m]',
    'max_position_error_after_convergence':
        'max |(x_e, y_e)| from convergence_time_before_s to the end [m] (null if never)',
    'max_abs_tau': 'max over samples of max(|tau_r|, |tau_l|) [N*m]',
    'control_effort': 'integral of (tau_r^2 + tau_l^2) dt [N^2*m^2*s]',
    'final_position_error': '|(x_e, y_e)| at the last sample [m]',
    'final_true_position_error':
        'velocity model: |(x_r - x_true, y_r - y_true)| at the last sample, the true pose '
        'rather than the odometry (they differ under slip) [m]; null for the torque model',
    'steady_position_error':
        f'mean position error over the last {STEADY_WINDOW_S:g} s of the run (the last '
        'quarter of a run shorter than 4 x that): the true pose where it is recorded '
        '(velocity model: x_true, y_true against x_r, y_r), else |(x_e, y_e)| [m]',
    'diverged': f'the error grew without bound: a non-finite value, or a final position '
                f'error above {DIVERGENCE_FACTOR:g} x max(initial error, '
                f'{DIVERGENCE_FLOOR:g} m)',
    'max_abs_v_c': 'max |v_c| over all samples [m/s]',
    'max_abs_omega_c': 'max |omega_c| over all samples [rad/s]',
    'final_speed': '|v| at the last sample, as measured [m/s]',
    'tv_rate_v_c': 'total variation of v_c per second, sum |v_c[k+1] - v_c[k]| / T [m/s^2]',
    'tv_rate_omega_c':
        'total variation of omega_c per second, sum |omega_c[k+1] - omega_c[k]| / T [rad/s^2]',
    'tv_rate_tau': 'total variation of tau_r plus that of tau_l, per second [N*m/s]',
    'hf_share_v_c': 'share of the energy of v_c (mean removed) above hf_cutoff_hz [0..1]',
    'hf_share_omega_c': 'share of the energy of omega_c (mean removed) above hf_cutoff_hz',
    'hf_share_tau': 'share of the energy of tau_r and tau_l (means removed) above '
                    'hf_cutoff_hz',
}


def settle_time(t: np.ndarray, ok: np.ndarray) -> float | None:
    """First time after which ``ok`` holds to the end of the arrays, or None if never."""
    if len(t) == 0 or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return float(t[0]) if len(bad) == 0 else float(t[bad[-1] + 1])


def _compiled(rows: int = 1, samples: int | None = None) -> Any:
    """
    Return the metric passes for ``rows`` runs: compiled (the kernel module) or as written.

    :func:`fsmc_ros.core.compiled.metric_passes_engine` chooses: the passes as written
    (:mod:`fsmc_ros.core.metric_passes`, the same floats) for a few runs on a cold cache,
    or for few ``samples`` (all rows together) in a process without numba.
    """
    from fsmc_ros.core import compiled
    if compiled.metric_passes_engine(rows, samples) == 'interpreted':
        from fsmc_ros.core import metric_passes
        return metric_passes
    return compiled_passes()


def compiled_passes() -> Any:
    """Return the kernel module with its metric passes compiled (or loaded) in this process."""
    from fsmc_ros.core import compiled, kernel
    if not compiled.loaded('passes'):
        with compiled.compiling('passes'):
            # one call of each with the argument types of the metrics' calls
            t, u = np.zeros(3), np.zeros(3)
            kernel.error_pass(t, u, u, u, 1.0, 0.05, 0.1, np.empty(ERROR_SLOTS))
            kernel.series_pass(u, np.empty((1, 2))[0])
            kernel.series_pass4(u, u, u, u, np.empty((1, 4, 2))[0])
            kernel.effort_pass(t, u, u)
    return kernel


def _rows(u: Any) -> np.ndarray:
    """
    Return a series as float rows (rows, n), each row contiguous: one row for a 1-D series.

    The metrics reduce each row alone, as a 1-D array: what matters is that a row's samples
    are contiguous (numpy's pairwise sums, the compiled passes), not where the rows are.
    """
    a = np.asarray(u, dtype=float)
    a = a[None, :] if a.ndim == 1 else a
    return a if a.strides[-1] == a.itemsize else np.ascontiguousarray(a)


def _run_rows(series: dict[str, Any], keys: Any,
              count: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Return t and the series ``keys`` as (count, samples) rows; refuse other shapes."""
    t = np.ascontiguousarray(series['t'], dtype=float)
    if len(t) < 2:
        raise ValueError('a run needs at least two samples to compute metrics')
    rows = {k: _rows(series[k]) for k in keys}
    for k, v in rows.items():
        if v.shape != (count, len(t)):
            raise ValueError(f'series {k!r} has shape {v.shape}, expected '
                             f'({count}, {len(t)}) for {count} runs of {len(t)} samples')
    return t, rows


def _series_sums(u: np.ndarray) -> np.ndarray:
    """Per row of the (rows, n) series: (total variation, max |u|), shape (rows, 2)."""
    passes = _compiled(len(u), u.size).series_pass
    out = np.empty((len(u), 2))
    for i in range(len(u)):
        passes(u[i], out[i])
    return out


def _chatter_sums(rows: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """:func:`_series_sums` of each command series present in ``rows``."""
    if not all(k in rows for k in CHATTER_SIGNALS) or \
            len({rows[k].shape for k in CHATTER_SIGNALS}) > 1:
        return {k: _series_sums(rows[k]) for k in CHATTER_SIGNALS if k in rows}
    # All four: one pass per row over the four (the same sums, fewer waits).
    u0, u1, u2, u3 = (rows[k] for k in CHATTER_SIGNALS)
    out = np.empty((len(u0), len(CHATTER_SIGNALS), 2))
    passes = _compiled(len(u0), u0.size).series_pass4
    for i in range(len(u0)):
        passes(u0[i], u1[i], u2[i], u3[i], out[i])
    return {k: out[:, c] for c, k in enumerate(CHATTER_SIGNALS)}


def _tv_rows(t: np.ndarray, sums: Sequence[np.ndarray]) -> np.ndarray:
    """Per row, the summed total variation of the series (their sums) per second of t."""
    tv = 0.0
    for s in sums:
        tv = tv + s[:, 0]
    return np.asarray(tv, dtype=float) / float(t[-1] - t[0])


def _hf_rows(t: np.ndarray, series: Sequence[np.ndarray], cutoff_hz: float) -> np.ndarray:
    """
    Per row, the high-frequency energy share of the pooled (rows, n) series.

    Row by row, each as a 1-D series: a run alone and in a batch meet the same arithmetic.
    """
    h = float(t[-1] - t[0]) / (len(t) - 1)  # [s] sample step
    freqs = np.fft.rfftfreq(len(t), h)   # increasing: the bins above a frequency are a tail
    first_high = int(np.searchsorted(freqs, cutoff_hz, side='right'))
    rows = len(series[0])
    high, total = np.zeros(rows), np.zeros(rows)
    rfft, mean, add = np.fft.rfft, np.mean, np.add.reduce
    for u in series:
        for i in range(rows):   # row by row: a run's arrays stay in the core's cache
            spectrum = rfft(u[i] - mean(u[i]))
            power = spectrum.real ** 2 + spectrum.imag ** 2   # |U(f)|^2
            total[i] += add(power[1:])
            high[i] += add(power[first_high:])
    return np.where(total > 0.0, high / np.where(total > 0.0, total, 1.0), 0.0)


def total_variation_rate(t: np.ndarray, *series: np.ndarray) -> float:
    """Return the summed total variation of the series per second of t (0 for none)."""
    if not series:
        return 0.0
    return float(_tv_rows(np.asarray(t, dtype=float),
                          [_series_sums(_rows(u)) for u in series])[0])


def high_frequency_share(t: np.ndarray, *series: np.ndarray,
                         cutoff_hz: float = CHATTER_FREQUENCY_HZ) -> float:
    """Share of the (mean-removed) spectral energy above ``cutoff_hz`` [Hz], series pooled."""
    if not series:
        return 0.0
    return float(_hf_rows(np.asarray(t, dtype=float), [_rows(u) for u in series],
                          cutoff_hz)[0])


def _chattering_rows(t: np.ndarray, rows: Mapping[str, np.ndarray], count: int,
                     cutoff_hz: float, spectral: bool,
                     sums: Mapping[str, np.ndarray]) -> dict[str, list[Any]]:
    out: dict[str, list[Any]] = {}
    for key, names in (('v_c', ('v_c',)), ('omega_c', ('omega_c',)),
                       ('tau', ('tau_r', 'tau_l'))):
        if all(n in rows for n in names):
            arrays = [rows[n] for n in names]
            out[f'tv_rate_{key}'] = _tv_rows(t, [sums[n] for n in names]).tolist()
            out[f'hf_share_{key}'] = (_hf_rows(t, arrays, cutoff_hz).tolist() if spectral
                                      else [None] * count)
        else:
            out[f'tv_rate_{key}'] = [None] * count
            out[f'hf_share_{key}'] = [None] * count
    out['hf_cutoff_hz'] = [float(cutoff_hz)] * count
    return out


def chattering_metrics(series: Mapping[str, np.ndarray],
                       cutoff_hz: float = CHATTER_FREQUENCY_HZ,
                       spectral: bool = True) -> dict[str, Any]:
    """
    Chattering measures of v_c, omega_c and tau (None for a series that is missing).

    ``spectral=False`` leaves the high-frequency shares None (no FFT: the tuning's cost
    uses only the total variations, and the FFTs are a fifth of an evaluation).
    """
    rows = {k: _rows(v) for k, v in series.items() if k in CHATTER_SIGNALS}
    out = _chattering_rows(np.asarray(series['t'], dtype=float), rows, 1, cutoff_hz,
                           spectral, _chatter_sums(rows))
    return {k: v[0] for k, v in out.items()}


def _json_float(x: float | None) -> float | None:
    if x is None or not math.isfinite(x):
        return None
    return float(x)


def _is_diverged(first: float, last: float, finite: bool) -> bool:
    return (not finite) or last > DIVERGENCE_FACTOR * max(first, DIVERGENCE_FLOOR)


def diverged(pos: np.ndarray) -> bool:
    """Whether a position-error series [m] grew without bound (see :data:`DEFINITIONS`)."""
    pos = np.asarray(pos, dtype=float)
    if len(pos) == 0:
        return False
    return _is_diverged(float(pos[0]), float(pos[-1]), bool(np.all(np.isfinite(pos))))


# The series the metrics read (any others in a series mapping are ignored).
CHATTER_SIGNALS = ('v_c', 'omega_c', 'tau_r', 'tau_l')
METRIC_INPUTS = ('x_e', 'y_e', 'theta_e', 'v', 'x_true', 'y_true', 'x_r', 'y_r',
                 *CHATTER_SIGNALS)


def compute_metrics(series: Mapping[str, np.ndarray], disturbance_window: tuple[float, float],
                    threshold: float = 0.05,
                    chatter_cutoff_hz: float = CHATTER_FREQUENCY_HZ,
                    spectral: bool = True) -> dict[str, Any]:
    """
    Metrics of a run; keys and definitions in :data:`DEFINITIONS` (None where undefined).

    ``spectral=False``: the ``hf_share_*`` are None (see :func:`chattering_metrics`).
    The run is the one row of :func:`compute_metrics_rows`, so a run alone and the same run
    in a batch give the same numbers bit for bit.
    """
    return compute_metrics_rows(series, [disturbance_window], threshold, chatter_cutoff_hz,
                                spectral)[0]


def steady_window(t: np.ndarray) -> int:
    """Index of the first sample of the steady window: the last min(10 s, T / 4)."""
    span = float(t[-1] - t[0])
    start = t[-1] - min(STEADY_WINDOW_S, 0.25 * span)
    return int(np.searchsorted(t, start, side='left'))


def _steady_errors(t: np.ndarray, rows: Mapping[str, np.ndarray]) -> np.ndarray:
    """Per row, the mean position error over the steady window [m] (DEFINITIONS)."""
    i = steady_window(t)
    if all(k in rows for k in ('x_true', 'y_true', 'x_r', 'y_r')):
        ex = rows['x_r'][:, i:] - rows['x_true'][:, i:]
        ey = rows['y_r'][:, i:] - rows['y_true'][:, i:]
    else:
        ex, ey = rows['x_e'][:, i:], rows['y_e'][:, i:]
    return np.mean(np.hypot(ex, ey), axis=1)


def compute_metrics_rows(series: Mapping[str, np.ndarray],
                         windows: Sequence[tuple[float, float]], threshold: float = 0.05,
                         chatter_cutoff_hz: float = CHATTER_FREQUENCY_HZ,
                         spectral: bool = True) -> list[dict[str, Any]]:
    """
    Metrics of several runs on one time base, one dict per run.

    ``series['t']`` is (n,), every other series (rows, n), or (n,) for one run; ``windows``
    are the runs' disturbance windows (one per row). Each row is reduced alone (compiled
    passes in sample order, an FFT per row), so row i's metrics equal those of run i by
    itself (:func:`compute_metrics`) bit for bit.
    """
    count = len(windows)
    t, rows = _run_rows(series, [k for k in series if k in METRIC_INPUTS], count)
    kernel = _compiled(count, count * len(t))
    err = np.empty((count, ERROR_SLOTS))
    for i, (t_d, _) in enumerate(windows):
        kernel.error_pass(t, rows['x_e'][i], rows['y_e'][i], rows['theta_e'][i], float(t_d),
                          float(threshold), THETA_THRESHOLD, err[i])
    sums = _chatter_sums(rows)
    n = len(t)
    col: dict[str, list[Any]] = {}
    for key, slot in (('convergence_time_before_s', SETTLE_BEFORE),
                      ('convergence_time_after_s', SETTLE_AFTER),
                      ('convergence_time_before_theta_s', SETTLE_BEFORE_THETA),
                      ('convergence_time_after_theta_s', SETTLE_AFTER_THETA)):
        col[key] = [None if math.isnan(v) else v for v in err[:, slot].tolist()]
    col['mean_abs_xe'] = (err[:, SUM_ABS_XE] / n).tolist()
    col['mean_abs_ye'] = (err[:, SUM_ABS_YE] / n).tolist()
    col['mean_abs_theta_e'] = (err[:, SUM_ABS_THETA_E] / n).tolist()
    col['rms_position_error'] = np.sqrt(err[:, SUM_POS2] / n).tolist()
    col['max_position_error'] = err[:, MAX_POS].tolist()
    col['max_position_error_after_convergence'] = [
        None if tc is None else v
        for tc, v in zip(col['convergence_time_before_s'],
                         err[:, MAX_POS_AFTER_SETTLE].tolist())]
    col['final_position_error'] = err[:, POS_LAST].tolist()
    if 'tau_r' in rows and 'tau_l' in rows:
        col['max_abs_tau'] = np.maximum(sums['tau_r'][:, 1], sums['tau_l'][:, 1]).tolist()
        col['control_effort'] = [kernel.effort_pass(t, rows['tau_r'][i], rows['tau_l'][i])
                                 for i in range(count)]
    else:
        col['max_abs_tau'] = col['control_effort'] = [None] * count
    col.update(_chattering_rows(t, rows, count, chatter_cutoff_hz, spectral, sums))
    col['diverged'] = [_is_diverged(first, last, finite == 1.0) for first, last, finite
                       in err[:, [POS_FIRST, POS_LAST, POS_FINITE]].tolist()]
    for key, name in (('max_abs_v_c', 'v_c'), ('max_abs_omega_c', 'omega_c')):
        col[key] = sums[name][:, 1].tolist() if name in sums else [None] * count
    col['final_speed'] = (np.abs(rows['v'][:, -1]).tolist() if 'v' in rows
                          else [None] * count)
    col['final_true_position_error'] = [None] * count
    if all(k in rows for k in ('x_true', 'y_true', 'x_r', 'y_r')):
        col['final_true_position_error'] = np.hypot(
            rows['x_r'][:, -1] - rows['x_true'][:, -1],
            rows['y_r'][:, -1] - rows['y_true'][:, -1]).tolist()
    col['steady_position_error'] = _steady_errors(t, rows).tolist()
    col['threshold_m'] = [float(threshold)] * count
    col['disturbance_start_s'] = [_json_float(float(w[0])) for w in windows]
    col['samples'] = [n] * count
    return [{k: (_json_float(v[i]) if isinstance(v[i], float) else v[i])
             for k, v in col.items()} for i in range(count)]


# The metrics of a tuning's cost (fsmc_ros.studies.tune), and the series they read.
COST_METRICS = ('mean_abs_xe', 'mean_abs_ye', 'mean_abs_theta_e', 'convergence_time_before_s',
                'convergence_time_after_s', 'diverged', 'tv_rate_v_c', 'tv_rate_omega_c')
COST_INPUTS = ('x_e', 'y_e', 'theta_e', 'v_c', 'omega_c')


def cost_metrics_rows(series: Mapping[str, np.ndarray], starts: Sequence[float],
                      threshold: float = 0.05) -> dict[str, np.ndarray]:
    """
    Return the metrics of :data:`COST_METRICS` of several runs, one array entry per run.

    ``series`` as :func:`compute_metrics_rows` (with the series of :data:`COST_INPUTS`),
    ``starts`` the runs' disturbance starts [s]. The same passes in the same order as
    :func:`compute_metrics_rows`, so the values are its values bit for bit, as floats: NaN
    where it gives None (a convergence time that never came), a non-finite value where it
    gives None for one (a diverged run); ``diverged`` is boolean. No dict per run, no other
    metric: a tuning evaluates thousands of runs for these few numbers.
    """
    count = len(starts)
    t, rows = _run_rows(series, COST_INPUTS, count)
    kernel = _compiled(count, count * len(t))
    err = np.empty((count, ERROR_SLOTS))
    x_e, y_e, theta_e = rows['x_e'], rows['y_e'], rows['theta_e']
    for i, t_d in enumerate(starts):
        kernel.error_pass(t, x_e[i], y_e[i], theta_e[i], float(t_d), float(threshold),
                          THETA_THRESHOLD, err[i])
    n = len(t)
    out = {'mean_abs_xe': err[:, SUM_ABS_XE] / n, 'mean_abs_ye': err[:, SUM_ABS_YE] / n,
           'mean_abs_theta_e': err[:, SUM_ABS_THETA_E] / n,
           'convergence_time_before_s': err[:, SETTLE_BEFORE].copy(),
           'convergence_time_after_s': err[:, SETTLE_AFTER].copy(),
           'diverged': np.array([_is_diverged(first, last, finite == 1.0)
                                 for first, last, finite
                                 in err[:, [POS_FIRST, POS_LAST, POS_FINITE]].tolist()],
                                dtype=bool).reshape(count)}
    for key in ('v_c', 'omega_c'):
        out[f'tv_rate_{key}'] = _tv_rows(t, [_series_sums(rows[key])])
    return out


# Metrics of a path run (issue 12); the goal condition is also the arrival controller's.
PATH_DEFINITIONS: dict[str, str] = {
    'goal_reached_s': 'first time, once the reference has stopped at the goal, from which the '
                      'robot stays within path.goal_tolerance of it (and of the goal yaw, '
                      'when given), slower than path.goal_speed_tolerance (and turning '
                      'slower than path.goal_omega_tolerance), for path.settle_time; null if '
                      'never [s]',
    'final_position_error': 'distance from the robot to the goal at the last sample [m]',
    'final_speed': '|v| of the robot at the last sample [m/s]',
    'final_yaw_error': '|wrap(goal yaw - theta)| at the last sample (null: no goal yaw) [rad]',
    'mean_cross_track_error': 'mean over the samples of the distance to the path curve [m]',
    'max_cross_track_error': 'max over the samples of the distance to the path curve [m]',
    'path_length_m': 'arc length of the path curve [m]',
    'path_duration_s': 'time at which the reference stops at the goal [s]',
}


def at_goal(distance: Any, speed: Any, yaw_error: Any, goal_tolerance: float,
            speed_tolerance: float, yaw_tolerance: float, omega: Any = None,
            omega_tolerance: float = math.inf) -> Any:
    """
    Whether the robot is at rest at the goal: distance [m], |v| [m/s], |yaw error| [rad].

    ``yaw_error`` is None (or NaN) when the path gives no goal yaw; |``omega``| [rad/s] is
    checked against a finite ``omega_tolerance`` (a robot turning on the spot is not at
    rest). Floats or arrays.
    """
    ok = (np.asarray(distance) < goal_tolerance) & (np.abs(np.asarray(speed)) < speed_tolerance)
    if yaw_error is not None:
        ye = np.abs(np.asarray(yaw_error, dtype=float))
        ok = ok & ((ye < yaw_tolerance) | np.isnan(ye))
    if omega is not None and omega_tolerance < math.inf:
        ok = ok & (np.abs(np.asarray(omega, dtype=float)) < omega_tolerance)
    return ok


def cross_track_errors(polyline: np.ndarray, x: Any, y: Any) -> np.ndarray:
    """
    Distance [m] of each point (x, y) to the polyline (M, 2).

    The nearest vertex is found with a k-d tree, then the distance to its two adjacent
    segments is exact; on a densely sampled smooth curve that is the distance to the curve.
    """
    from scipy.spatial import cKDTree
    pts = np.column_stack([np.asarray(x, dtype=float).ravel(),
                           np.asarray(y, dtype=float).ravel()])
    poly = np.asarray(polyline, dtype=float)
    if len(poly) == 1:
        return np.hypot(*(pts - poly[0]).T)
    _, j = cKDTree(poly).query(pts)
    best = np.full(len(pts), np.inf)
    for a_idx in (np.maximum(j - 1, 0), np.minimum(j, len(poly) - 2)):
        a, b = poly[a_idx], poly[a_idx + 1]
        ab = b - a
        den = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
        lam = np.clip(np.sum((pts - a) * ab, axis=1) / den, 0.0, 1.0)
        best = np.minimum(best, np.hypot(*(pts - a - lam[:, None] * ab).T))
    return best


def first_settled(t: Any, ok: Any, settle_time: float) -> tuple[int, int] | None:
    """
    Return (i0, i1): the first run of samples i0..i1 where ``ok`` holds over ``settle_time``.

    i1 is the first sample of the run at t >= t[i0] + settle_time [s]; None if none lasts
    that long. With settle_time 0, i0 = i1 is the first sample where ``ok`` holds.
    """
    t = np.asarray(t, dtype=float)
    ok = np.asarray(ok, dtype=bool)
    edges = np.diff(np.concatenate([[0], ok.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    for i0, stop in zip(starts, ends):
        i1 = i0 + int(np.searchsorted(t[i0:stop], t[i0] + settle_time - 1e-12))
        if i1 < stop:
            return int(i0), int(i1)
    return None


def path_metrics(series: Mapping[str, np.ndarray], polyline: np.ndarray,
                 goal: tuple[float, float], goal_yaw: float | None, path_duration_s: float,
                 path_length_m: float, goal_tolerance: float = 0.05,
                 speed_tolerance: float = 0.02, yaw_tolerance: float = 0.1,
                 settle_time: float = 0.0,
                 omega_tolerance: float = math.inf) -> dict[str, Any]:
    """
    Path metrics of a run (keys of :data:`PATH_DEFINITIONS`) from ``t, x, y, theta, v``.

    The goal is reached when :func:`at_goal` has held for ``settle_time`` [s]
    (:func:`first_settled`); ``goal_reached_s`` is the start of that stretch. A finite
    ``omega_tolerance`` [rad/s] also needs the series' ``omega``.
    """
    t = np.asarray(series['t'], dtype=float)
    x = np.asarray(series['x'], dtype=float)
    y = np.asarray(series['y'], dtype=float)
    v = np.asarray(series['v'], dtype=float)
    dist = np.hypot(x - goal[0], y - goal[1])
    yaw_err = None
    if goal_yaw is not None:
        theta = np.asarray(series['theta'], dtype=float)
        yaw_err = np.abs(math.pi - (math.pi - (goal_yaw - theta)) % (2.0 * math.pi))
    omega = series['omega'] if omega_tolerance < math.inf else None
    ok = at_goal(dist, v, yaw_err, goal_tolerance, speed_tolerance, yaw_tolerance, omega,
                 omega_tolerance)
    ok &= t >= path_duration_s
    settled = first_settled(t, ok, settle_time)
    cte = cross_track_errors(polyline, x, y)
    return {
        'goal_reached_s': float(t[settled[0]]) if settled is not None else None,
        'final_position_error': float(dist[-1]),
        'final_speed': float(abs(v[-1])),
        'final_yaw_error': float(yaw_err[-1]) if yaw_err is not None else None,
        'mean_cross_track_error': float(np.mean(cte)),
        'max_cross_track_error': float(np.max(cte)),
        'path_length_m': float(path_length_m),
        'path_duration_s': float(path_duration_s),
    }
