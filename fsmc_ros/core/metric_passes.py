"""
The metrics' passes over the samples of one run, as plain loops (compiled by the kernel).

:mod:`fsmc_ros.core.kernel` compiles these functions with numba as they are written;
:mod:`fsmc_ros.core.metrics` calls the compiled ones, row by row, so a run's metrics do not
depend on the other runs of a batch. Sums run in sample order. Units as the metrics'
(:data:`fsmc_ros.core.metrics.DEFINITIONS`).
"""

from __future__ import annotations

import math

import numpy as np

# Slots of error_pass's output.
(SUM_ABS_XE, SUM_ABS_YE, SUM_ABS_THETA_E, SUM_POS2, MAX_POS, POS_FIRST, POS_LAST, POS_FINITE,
 SETTLE_BEFORE, SETTLE_AFTER, SETTLE_BEFORE_THETA, SETTLE_AFTER_THETA,
 MAX_POS_AFTER_SETTLE) = range(13)
ERROR_SLOTS = 13


def position_error(x_e: float, y_e: float) -> float:
    """Return |(x_e, y_e)| [m]: sqrt(x_e^2 + y_e^2), or hypot where the squares overflow."""
    p2 = x_e * x_e + y_e * y_e
    return math.sqrt(p2) if p2 < math.inf else math.hypot(x_e, y_e)   # NaN: hypot too


def error_pass(t: np.ndarray, x_e: np.ndarray, y_e: np.ndarray, theta_e: np.ndarray,
               t_d: float, threshold: float, theta_threshold: float,
               out: np.ndarray) -> None:
    """
    One pass over a run's errors: the sums, extremes and convergence times of the metrics.

    ``out`` (:data:`ERROR_SLOTS`) receives, in the order of the slot names above: the sums
    of |x_e|, |y_e|, |theta_e| and of the squared position error |(x_e, y_e)|^2 [m^2], its
    max [m] (NaN if a sample is NaN), first and last value, 1.0 if every one is finite,
    the four settle times [s] (:func:`fsmc_ros.core.metrics.settle_time` on the samples
    before t_d, and from t_d when t_d is finite; position then heading; NaN for none) and
    the max position error from the settle time before t_d on (NaN for none). Sums run in
    sample order.
    """
    n = len(t)
    # per criterion (position, heading) x segment (before t_d, from t_d): the state of the
    # settle time: first and last sample, whether the last is ok, whether one was bad, and
    # the first ok sample after the latest bad one
    first = np.full(4, -1)
    last = np.full(4, -1)
    last_ok = np.zeros(4, dtype=np.bool_)
    bad_seen = np.zeros(4, dtype=np.bool_)
    pending = np.zeros(4, dtype=np.bool_)
    after_bad = np.full(4, -1)
    s_x = s_y = s_th = s_p2 = 0.0
    p_max = -np.inf
    nan_seen = False
    finite = True
    after_on = math.isfinite(t_d)
    for k in range(n):
        ex, ey, eth = x_e[k], y_e[k], theta_e[k]
        pos = position_error(ex, ey)
        s_x += abs(ex)
        s_y += abs(ey)
        s_th += abs(eth)
        s_p2 += ex * ex + ey * ey
        if pos != pos:
            nan_seen = True
        elif pos > p_max:
            p_max = pos
        if not math.isfinite(pos):
            finite = False
        seg = 0 if t[k] < t_d else 1
        if seg == 1 and not after_on:
            continue
        for c in range(2):
            j = 2 * c + seg
            ok = pos < threshold if c == 0 else abs(eth) < theta_threshold
            if first[j] < 0:
                first[j] = k
            last[j] = k
            last_ok[j] = ok
            if not ok:
                bad_seen[j] = True
                pending[j] = True
            elif pending[j]:
                after_bad[j] = k
                pending[j] = False
    out[SUM_ABS_XE], out[SUM_ABS_YE], out[SUM_ABS_THETA_E], out[SUM_POS2] = s_x, s_y, s_th, s_p2
    out[MAX_POS] = np.nan if nan_seen else p_max
    out[POS_FIRST] = position_error(x_e[0], y_e[0])
    out[POS_LAST] = position_error(x_e[n - 1], y_e[n - 1])
    out[POS_FINITE] = 1.0 if finite else 0.0
    for j in range(4):
        if last[j] < 0 or not last_ok[j]:
            settle = np.nan
        elif not bad_seen[j]:
            settle = t[first[j]]
        else:
            settle = t[after_bad[j]]
        out[SETTLE_BEFORE + j] = settle
    t_c = out[SETTLE_BEFORE]
    m = -np.inf
    nan_after = False
    if t_c == t_c:
        for k in range(n):
            if t[k] >= t_c:
                pos = position_error(x_e[k], y_e[k])
                if pos != pos:
                    nan_after = True
                elif pos > m:
                    m = pos
    out[MAX_POS_AFTER_SETTLE] = np.nan if (nan_after or t_c != t_c) else m


def series_pass(u: np.ndarray, out: np.ndarray) -> None:
    """``out[0]`` = sum |u[k+1] - u[k]|, ``out[1]`` = max |u| (NaN if a sample is NaN)."""
    tv = 0.0
    m = -np.inf
    nan_seen = False
    for k in range(len(u)):
        a = abs(u[k])
        if a != a:
            nan_seen = True
        elif a > m:
            m = a
        if k > 0:
            tv += abs(u[k] - u[k - 1])
    out[0] = tv
    out[1] = np.nan if nan_seen else m


def series_pass4(u0: np.ndarray, u1: np.ndarray, u2: np.ndarray, u3: np.ndarray,
                 out: np.ndarray) -> None:
    """
    :func:`series_pass` of four series of one length at once into ``out[i]`` (4, 2).

    Each series has its own sums, in its own sample order (the same floats as four
    :func:`series_pass`); in one loop the four sums' additions overlap instead of waiting
    for each other.
    """
    tv0 = tv1 = tv2 = tv3 = 0.0
    m0 = m1 = m2 = m3 = -np.inf
    nan0 = nan1 = nan2 = nan3 = False
    for k in range(len(u0)):
        a0, a1, a2, a3 = abs(u0[k]), abs(u1[k]), abs(u2[k]), abs(u3[k])
        if a0 != a0:
            nan0 = True
        elif a0 > m0:
            m0 = a0
        if a1 != a1:
            nan1 = True
        elif a1 > m1:
            m1 = a1
        if a2 != a2:
            nan2 = True
        elif a2 > m2:
            m2 = a2
        if a3 != a3:
            nan3 = True
        elif a3 > m3:
            m3 = a3
        if k > 0:
            tv0 += abs(u0[k] - u0[k - 1])
            tv1 += abs(u1[k] - u1[k - 1])
            tv2 += abs(u2[k] - u2[k - 1])
            tv3 += abs(u3[k] - u3[k - 1])
    out[0, 0], out[1, 0], out[2, 0], out[3, 0] = tv0, tv1, tv2, tv3
    out[0, 1] = np.nan if nan0 else m0
    out[1, 1] = np.nan if nan1 else m1
    out[2, 1] = np.nan if nan2 else m2
    out[3, 1] = np.nan if nan3 else m3


def effort_pass(t: np.ndarray, tau_r: np.ndarray, tau_l: np.ndarray) -> float:
    """Trapezoidal integral of tau_r^2 + tau_l^2 over t [N^2*m^2*s]."""
    total = 0.0
    prev = tau_r[0] * tau_r[0] + tau_l[0] * tau_l[0]
    for k in range(1, len(t)):
        sq = tau_r[k] * tau_r[k] + tau_l[k] * tau_l[k]
        total += 0.5 * (sq + prev) * (t[k] - t[k - 1])
        prev = sq
    return total
