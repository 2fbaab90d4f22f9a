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
from collections.abc import Mapping

import numpy as np

THETA_THRESHOLD = 0.05  # [rad] threshold of the heading convergence times
# A run has diverged when its final position error exceeds this many times the larger of
# its initial error and DIVERGENCE_FLOOR, or when a value is not finite.
DIVERGENCE_FACTOR = 10.0
DIVERGENCE_FLOOR = 0.1  # [m]
CHATTER_FREQUENCY_HZ = 5.0  # [Hz] default cut-off of the high-frequency energy share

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


def total_variation_rate(t: np.ndarray, *series: np.ndarray) -> float:
    """Return the summed total variation of the series per second of t."""
    span = float(t[-1] - t[0])
    tv = sum(float(np.sum(np.abs(np.diff(np.asarray(u, dtype=float))))) for u in series)
    return tv / span


def high_frequency_share(t: np.ndarray, *series: np.ndarray,
                         cutoff_hz: float = CHATTER_FREQUENCY_HZ) -> float:
    """Share of the (mean-removed) spectral energy above ``cutoff_hz`` [Hz], series pooled."""
    h = float(t[-1] - t[0]) / (len(t) - 1)  # [s] sample step
    freqs = np.fft.rfftfreq(len(t), h)
    high = total = 0.0
    for u in series:
        u = np.asarray(u, dtype=float)
        power = np.abs(np.fft.rfft(u - np.mean(u))) ** 2
        total += float(np.sum(power[1:]))
        high += float(np.sum(power[freqs > cutoff_hz]))
    return high / total if total > 0.0 else 0.0


def chattering_metrics(series: Mapping[str, np.ndarray],
                       cutoff_hz: float = CHATTER_FREQUENCY_HZ,
                       spectral: bool = True) -> dict[str, Any]:
    """
    Chattering measures of v_c, omega_c and tau (None for a series that is missing).

    ``spectral=False`` leaves the high-frequency shares None (no FFT: the tuning's cost
    uses only the total variations, and the FFTs are a fifth of an evaluation).
    """
    t = np.asarray(series['t'], dtype=float)
    out: dict[str, Any] = {}
    for key, names in (('v_c', ('v_c',)), ('omega_c', ('omega_c',)),
                       ('tau', ('tau_r', 'tau_l'))):
        if all(n in series for n in names):
            arrays = [np.asarray(series[n], dtype=float) for n in names]
            out[f'tv_rate_{key}'] = total_variation_rate(t, *arrays)
            out[f'hf_share_{key}'] = (high_frequency_share(t, *arrays, cutoff_hz=cutoff_hz)
                                      if spectral else None)
        else:
            out[f'tv_rate_{key}'] = None
            out[f'hf_share_{key}'] = None
    out['hf_cutoff_hz'] = float(cutoff_hz)
    return out


def _json_float(x: float | None) -> float | None:
    if x is None or not math.isfinite(x):
        return None
    return float(x)


def diverged(pos: np.ndarray) -> bool:
    """Whether a position-error series [m] grew without bound (see :data:`DEFINITIONS`)."""
    if len(pos) == 0:
        return False
    if not np.all(np.isfinite(pos)):
        return True
    return bool(pos[-1] > DIVERGENCE_FACTOR * max(float(pos[0]), DIVERGENCE_FLOOR))


def _abs_max(series: Mapping[str, np.ndarray], name: str) -> float | None:
    if name not in series:
        return None
    return float(np.max(np.abs(np.asarray(series[name], dtype=float))))


def compute_metrics(series: Mapping[str, np.ndarray], disturbance_window: tuple[float, float],
                    threshold: float = 0.05,
                    chatter_cutoff_hz: float = CHATTER_FREQUENCY_HZ,
                    spectral: bool = True) -> dict[str, Any]:
    """
    Metrics of a run; keys and definitions in :data:`DEFINITIONS` (None where undefined).

    ``spectral=False``: the ``hf_share_*`` are None (see :func:`chattering_metrics`).
    """
    t = np.asarray(series['t'], dtype=float)
    if len(t) < 2:
        raise ValueError('a run needs at least two samples to compute metrics')
    x_e = np.asarray(series['x_e'], dtype=float)
    y_e = np.asarray(series['y_e'], dtype=float)
    th_e = np.asarray(series['theta_e'], dtype=float)
    pos = np.hypot(x_e, y_e)
    out_extra: dict[str, Any] = {
        'diverged': diverged(pos),
        'max_abs_v_c': _abs_max(series, 'v_c'),
        'max_abs_omega_c': _abs_max(series, 'omega_c'),
        'final_speed': (abs(float(np.asarray(series['v'])[-1])) if 'v' in series else None),
        'final_true_position_error': None}
    if all(k in series for k in ('x_true', 'y_true', 'x_r', 'y_r')):
        out_extra['final_true_position_error'] = float(np.hypot(
            series['x_r'][-1] - series['x_true'][-1], series['y_r'][-1] - series['y_true'][-1]))
    t_d = disturbance_window[0]
    before = t < t_d
    after = ~before
    out: dict[str, Any] = {}
    for suffix, err, thr in (('', pos, threshold), ('_theta', np.abs(th_e), THETA_THRESHOLD)):
        ok = err < thr
        out[f'convergence_time_before{suffix}_s'] = (
            settle_time(t[before], ok[before]) if before.any() else None)
        out[f'convergence_time_after{suffix}_s'] = (
            settle_time(t[after], ok[after]) if after.any() and math.isfinite(t_d) else None)
    out['mean_abs_xe'] = float(np.mean(np.abs(x_e)))
    out['mean_abs_ye'] = float(np.mean(np.abs(y_e)))
    out['mean_abs_theta_e'] = float(np.mean(np.abs(th_e)))
    out['rms_position_error'] = float(np.sqrt(np.mean(pos * pos)))
    out['max_position_error'] = float(np.max(pos))
    t_c = out['convergence_time_before_s']
    out['max_position_error_after_convergence'] = (
        float(np.max(pos[t >= t_c])) if t_c is not None else None)
    out['final_position_error'] = float(pos[-1])
    if 'tau_r' in series and 'tau_l' in series:
        tau_r = np.asarray(series['tau_r'], dtype=float)
        tau_l = np.asarray(series['tau_l'], dtype=float)
        out['max_abs_tau'] = float(max(np.max(np.abs(tau_r)), np.max(np.abs(tau_l))))
        sq = tau_r * tau_r + tau_l * tau_l
        out['control_effort'] = float(np.sum(0.5 * (sq[1:] + sq[:-1]) * np.diff(t)))
    else:
        out['max_abs_tau'] = None
        out['control_effort'] = None
    out.update(chattering_metrics(series, chatter_cutoff_hz, spectral))
    out.update(out_extra)
    out['threshold_m'] = float(threshold)
    out['disturbance_start_s'] = _json_float(t_d)
    out['samples'] = int(len(t))
    return {k: (_json_float(v) if isinstance(v, float) else v) for k, v in out.items()}


# Metrics of a path run (issue 12); the goal condition is also the arrival controller's.
PATH_DEFINITIONS: dict[str, str] = {
    'goal_reached_s': 'first time, once the reference has stopped at the goal, with the robot '
                      'within path.goal_tolerance of it (and of the goal yaw, when given), '
                      'slower than path.goal_speed_tolerance; null if never [s]',
    'final_position_error': 'distance from the robot to the goal at the last sample [m]',
    'final_speed': '|v| of the robot at the last sample [m/s]',
    'final_yaw_error': '|wrap(goal yaw - theta)| at the last sample (null: no goal yaw) [rad]',
    'mean_cross_track_error': 'mean over the samples of the distance to the path curve [m]',
    'max_cross_track_error': 'max over the samples of the distance to the path curve [m]',
    'path_length_m': 'arc length of the path curve [m]',
    'path_duration_s': 'time at which the reference stops at the goal [s]',
}


def at_goal(distance: Any, speed: Any, yaw_error: Any, goal_tolerance: float,
            speed_tolerance: float, yaw_tolerance: float) -> Any:
    """
    Whether the robot is at rest at the goal: distance [m], |v| [m/s], |yaw error| [rad].

    ``yaw_error`` is None (or NaN) when the path gives no goal yaw. Floats or arrays.
    """
    ok = (np.asarray(distance) < goal_tolerance) & (np.abs(np.asarray(speed)) < speed_tolerance)
    if yaw_error is not None:
        ye = np.abs(np.asarray(yaw_error, dtype=float))
        ok = ok & ((ye < yaw_tolerance) | np.isnan(ye))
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


def path_metrics(series: Mapping[str, np.ndarray], polyline: np.ndarray,
                 goal: tuple[float, float], goal_yaw: float | None, path_duration_s: float,
                 path_length_m: float, goal_tolerance: float = 0.05,
                 speed_tolerance: float = 0.02, yaw_tolerance: float = 0.1) -> dict[str, Any]:
    """Path metrics of a run (keys of :data:`PATH_DEFINITIONS`) from ``t, x, y, theta, v``."""
    t = np.asarray(series['t'], dtype=float)
    x = np.asarray(series['x'], dtype=float)
    y = np.asarray(series['y'], dtype=float)
    v = np.asarray(series['v'], dtype=float)
    dist = np.hypot(x - goal[0], y - goal[1])
    yaw_err = None
    if goal_yaw is not None:
        theta = np.asarray(series['theta'], dtype=float)
        yaw_err = np.abs(math.pi - (math.pi - (goal_yaw - theta)) % (2.0 * math.pi))
    ok = at_goal(dist, v, yaw_err, goal_tolerance, speed_tolerance, yaw_tolerance)
    ok &= t >= path_duration_s
    cte = cross_track_errors(polyline, x, y)
    return {
        'goal_reached_s': float(t[np.argmax(ok)]) if ok.any() else None,
        'final_position_error': float(dist[-1]),
        'final_speed': float(abs(v[-1])),
        'final_yaw_error': float(yaw_err[-1]) if yaw_err is not None else None,
        'mean_cross_track_error': float(np.mean(cte)),
        'max_cross_track_error': float(np.max(cte)),
        'path_length_m': float(path_length_m),
        'path_duration_s': float(path_duration_s),
    }
