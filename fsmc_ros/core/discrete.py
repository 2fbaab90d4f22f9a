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
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple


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


def gain_checks(config: Any, v_r: float) -> list[GainCheck]:
    """Every loop rate of ``config`` against its bound at ``scenario.dt`` (see module doc)."""
    dt = config.scenario.dt
    delay = loop_delay_steps(config)
    bound = discrete_gain_bound(delay)
    return [GainCheck(name, rate, rate * dt, bound, delay)
            for name, rate in loop_rates(config, v_r)]


def stability_warnings(config: Any, v_r: float) -> list[str]:
    """One line per gain whose rate times the step is past its discrete stability bound."""
    dt = config.scenario.dt
    return [c.message(dt) for c in gain_checks(config, v_r) if not c.stable]
