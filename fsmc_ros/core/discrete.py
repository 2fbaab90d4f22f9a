"""
Discrete-time stability bounds of the gains (doc/real_bases.md).

Near the sliding surface every law reduces each of its error channels to a first-order loop
e' = -a e with a rate a [1/s] made of its gains (linearised: the boundary layer
G s / (|s| + delta) has slope G / delta at s = 0; the terminal term beta sig(s)^(q/p) is
counted with slope beta, its value at |s| = 1). Sampled at dt with the command held and the
measurement d steps old, the loop is e_{k+1} = e_k - a dt e_{k-d}, which is stable if and
only if

    a dt < 2 sin(pi / (2 (2 d + 1)))          (d = 0: 2; d = 1: 1; d = 2: 0.618)

(the roots of z^(d+1) - z^d + a dt leave the unit circle at z = e^(i pi / (2 d + 1))). The
velocity base adds its command delay and its wheel lag T, counted as a delay of T / dt
steps (the phase lag of a first-order lag at low frequency), so d = delay_steps + delay / dt
+ T / dt, used in the formula as a real number.

The turn damping of ``offset_ism`` (omega_c -= tau_a D, D the filtered difference of the
measured turn rate, doc/offset_ism.md) is an inner loop through the base model itself:
turn gain g, the command delayed by d whole steps, the wheel lag p = exp(-dt / T) held over
each step, the filter q = exp(-dt / tau_f). Its characteristic polynomial is

    dt (z - p) (z - q) z^d + g tau_a (1 - p) (1 - q) (z - 1) = 0,

and :func:`turn_damping_bound` is the largest g tau_a with every root inside the unit
circle. Closed, the inner loop lengthens the turn's lag by about g tau_a: the offset point's
loop is checked with that much more delay.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np


class GainCheck(NamedTuple):
    """One loop rate of a law against its discrete stability bound."""

    name: str        # the gains that make the rate, e.g. 'kinematic.k + g_hat_max/delta'
    rate: float      # [1/s]
    product: float   # rate x dt
    bound: float     # the largest stable rate x dt
    delay: float     # loop delay d [steps] the bound was computed for

    @property
    def stable(self) -> bool:
        """Whether rate x dt is below the bound."""
        return self.product < self.bound

    def message(self, dt: float) -> str:
        """One line saying which gain times the step is past its bound."""
        return (f'{self.name} = {self.rate:.4g} 1/s times dt = {dt:g} s is '
                f'{self.product:.3g}, past the discrete stability bound {self.bound:.3g} '
                f'(loop delay {self.delay:.3g} steps): lower the gain or raise the rate')


def discrete_gain_bound(delay_steps: float) -> float:
    """Largest a dt for which e_{k+1} = e_k - a dt e_{k-d} is stable, d = ``delay_steps``."""
    d = max(0.0, float(delay_steps))
    return 2.0 * math.sin(math.pi / (2.0 * (2.0 * d + 1.0)))


def turn_damping_stable(gain: float, dt: float, delay_steps: int, lag: float,
                        filter_tau: float) -> bool:
    """
    Whether the turn damping's inner loop is stable at g tau_a = ``gain`` [s] (module doc).

    ``delay_steps`` whole steps of command delay, ``lag`` [s] the wheels' time constant T,
    ``filter_tau`` [s] that of the derivative's filter (0: the raw difference).
    """
    p = math.exp(-dt / lag) if lag > 0.0 else 0.0
    q = math.exp(-dt / filter_tau) if filter_tau > 0.0 else 0.0
    poly = dt * np.polymul([1.0, -p - q, p * q], [1.0] + [0.0] * int(delay_steps))
    poly[-2:] += gain * (1.0 - p) * (1.0 - q) * np.array([1.0, -1.0])
    return bool(np.max(np.abs(np.roots(poly))) < 1.0)


def turn_damping_bound(dt: float, delay_steps: int, lag: float, filter_tau: float) -> float:
    """
    Largest g tau_a [s] for which the turn damping's inner loop is stable (module doc).

    Bisection on :func:`turn_damping_stable` (stable at 0, unstable past the bound).
    """
    lo, hi = 0.0, 1.0
    while turn_damping_stable(hi, dt, delay_steps, lag, filter_tau) and hi < 1e3:
        lo, hi = hi, 2.0 * hi
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if turn_damping_stable(mid, dt, delay_steps, lag,
                                                  filter_tau) else (lo, mid)
    return lo


def loop_delay_steps(config: Any) -> float:
    """Loop delay d [control steps] of the plant model (0 for the torque robot)."""
    if not config.plant.commands_velocity:
        return 0.0
    b, dt = config.base, config.scenario.dt
    return float(b.delay_steps) + b.delay / dt + b.wheel_time_constant / dt


def loop_rates(config: Any, v_r: float) -> list[tuple]:
    """
    (name, rate [1/s]) of every loop of the configured law, ``v_r`` the peak reference speed.

    paper, coupled: the linear surface k + G_hat_max / delta and the angular alpha + beta;
    coupled adds the lateral loop y_e' = -k_phi v_r^2 y_e of its arctan surface; kanayama:
    K_x, v_r K_theta and v_r sqrt(K_y) (its linearisation's damping and natural rates);
    smc_sign: k and alpha; offset_ism: K + lambda + G_hat_max / delta of each axis of its
    point (doc/offset_ism.md). The torque robot adds the dynamic law mu + epsilon / delta_d.
    """
    p = config.kinematic
    rates: list[tuple] = []
    if p.law in ('paper', 'coupled'):
        rates.append(('kinematic.k + g_hat_max/delta', p.k + p.g_hat_max / p.delta))
        rates.append(('kinematic.alpha + beta', p.alpha + p.beta))
    if p.law == 'coupled':
        rates.append(('kinematic.k_phi v_r^2', p.k_phi * v_r * v_r))
    if p.law == 'kanayama':
        rates.append(('kinematic.k_x', p.k_x))
        rates.append(('v_r kinematic.k_theta', v_r * p.k_theta))
        rates.append(('v_r sqrt(kinematic.k_y)', v_r * math.sqrt(p.k_y)))
    if p.law == 'offset_ism':
        # each axis of the offset point: sigma' = -(K + G/delta) sigma, e' = -lambda e on it
        rates.append(('kinematic.ism_k + ism_lambda + g_hat_max/delta',
                      p.ism_k + p.ism_lambda + p.g_hat_max / p.delta))
    if p.law == 'smc_sign':
        rates.append(('kinematic.k', p.k))
        rates.append(('kinematic.alpha', p.alpha))
    if not config.plant.commands_velocity:
        d = config.dynamic
        rates.append(('dynamic.mu_v + epsilon_v/delta_v', d.mu_v + d.epsilon_v / d.delta_v))
        rates.append(('dynamic.mu_omega + epsilon_omega/delta_omega',
                      d.mu_omega + d.epsilon_omega / d.delta_omega))
    return rates


def turn_damping_check(config: Any) -> GainCheck | None:
    """
    Check the turn damping of ``offset_ism`` against :func:`turn_damping_bound` (base model).

    The rate is g tau_a / dt [1/s] (g = ``base.omega_gain``), so that rate x dt = g tau_a;
    None when there is no damping or no velocity base model to check it on.
    """
    p, dt = config.kinematic, config.scenario.dt
    if (p.law != 'offset_ism' or p.ism_turn_damping <= 0.0
            or not config.plant.commands_velocity):
        return None
    b = config.base
    delay = math.ceil(float(b.delay_steps) + b.delay / dt - 1e-9)
    gain = b.omega_gain * p.ism_turn_damping
    bound = turn_damping_bound(dt, delay, b.wheel_time_constant, p.ism_turn_filter)
    return GainCheck('base.omega_gain x kinematic.ism_turn_damping / dt', gain / dt, gain,
                     bound, float(delay))


def gain_checks(config: Any, v_r: float) -> list[GainCheck]:
    """Every loop rate of ``config`` against its bound at ``scenario.dt`` (see module doc)."""
    dt = config.scenario.dt
    delay = loop_delay_steps(config)
    damping = turn_damping_check(config)
    if damping is not None:
        delay += damping.product / dt   # the closed inner loop: about g tau_a more lag
    bound = discrete_gain_bound(delay)
    checks = [GainCheck(name, rate, rate * dt, bound, delay)
              for name, rate in loop_rates(config, v_r)]
    return checks + ([damping] if damping is not None else [])


def stability_warnings(config: Any, v_r: float) -> list[str]:
    """One line per gain whose rate times the step is past its discrete stability bound."""
    dt = config.scenario.dt
    return [c.message(dt) for c in gain_checks(config, v_r) if not c.stable]
