"""
A seeded, safe identification sequence for a velocity base (``fsmc identify``'s input).

The first half is steps (each ``step_s`` long): the speed forward then back by the same
amount (so the base comes back near its start), the turn rate at a random level each step;
the second half is a chirp of both axes from ``f0`` to ``f1`` Hz (the turn rate in
quadrature with the speed, so the two do not move together). Every value is within the
limits given; after ``duration`` the command is zero. A pure function of t and the seed:
the node that publishes it (``excitation``) adds the watchdogs (stale /odom, radius).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from fsmc_ros.core.identify import VelocityLog
    from fsmc_ros.core.params import Config


@dataclasses.dataclass(frozen=True)
class Excitation:
    """The identification sequence: limits [m/s, rad/s], duration [s], step length, chirp."""

    v_max: float = 0.3
    omega_max: float = 1.0
    duration: float = 60.0
    seed: int = 0
    step_s: float = 2.0
    f0: float = 0.05   # chirp start [Hz]
    f1: float = 1.0    # chirp end [Hz]

    def __post_init__(self) -> None:
        """Draw the step levels of the seed."""
        n = max(int(math.ceil(0.5 * self.duration / self.step_s)), 1)
        rng = np.random.default_rng(int(self.seed))
        speed = rng.uniform(0.3, 1.0, (n + 1) // 2 + 1)
        v = np.empty(n)
        v[0::2] = speed[:len(v[0::2])]
        v[1::2] = -speed[:len(v[1::2])]
        object.__setattr__(self, '_v_steps', v * self.v_max)
        object.__setattr__(self, '_w_steps', rng.uniform(-1.0, 1.0, n) * self.omega_max)

    def command(self, t: float) -> tuple[float, float]:
        """Return (v [m/s], omega [rad/s]) at time t [s] from the start."""
        if t < 0.0 or t >= self.duration:
            return 0.0, 0.0
        half = 0.5 * self.duration
        if t < half:
            i = min(int(t / self.step_s), len(self._v_steps) - 1)
            return float(self._v_steps[i]), float(self._w_steps[i])
        tau, span = t - half, half
        phase = 2.0 * math.pi * (self.f0 * tau + 0.5 * (self.f1 - self.f0) * tau ** 2 / span)
        return (0.6 * self.v_max * math.sin(phase),
                0.8 * self.omega_max * math.sin(phase + 0.5 * math.pi) * min(tau, 1.0))

    def commands(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the commands at the times t [s] (arrays)."""
        pairs = [self.command(float(x)) for x in np.asarray(t, dtype=float)]
        arr = np.array(pairs, dtype=float).reshape(-1, 2)
        return arr[:, 0], arr[:, 1]


@dataclasses.dataclass(frozen=True)
class ConstantCommand:
    """A constant command (v [m/s], omega [rad/s]) for ``duration`` [s]: a step response."""

    v: float
    omega: float
    duration: float

    def commands(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the commands at the times t [s] (zero from ``duration`` on)."""
        on = (np.asarray(t, dtype=float) < self.duration).astype(float)
        return self.v * on, self.omega * on


def response_summary(log: VelocityLog, v_cmd: float, omega_cmd: float,
                     settle: float = 0.5) -> dict[str, float]:
    """
    Summarise the response to a constant command over its last (1 - ``settle``) share.

    Mean, standard deviation and peak-to-peak of v [m/s] and omega [rad/s], their ratio to
    the command, and the dominant period [s] of omega's swing (inf when it does not swing).
    """
    t = np.asarray(log.t, dtype=float)
    keep = t >= settle * t[-1]
    out: dict[str, float] = {'v_command': v_cmd, 'omega_command': omega_cmd}
    for name, series, cmd in (('v', log.v, v_cmd), ('omega', log.omega, omega_cmd)):
        x = np.asarray(series, dtype=float)[keep]
        out[f'{name}_mean'] = float(np.mean(x))
        out[f'{name}_std'] = float(np.std(x))
        out[f'{name}_peak_to_peak'] = float(np.ptp(x))
        out[f'{name}_over_command'] = float(np.mean(x) / cmd) if cmd != 0.0 else math.nan
    w = np.asarray(log.omega, dtype=float)[keep]
    w = w - np.mean(w)
    if len(w) > 8 and np.std(w) > 1e-6:
        spectrum = np.abs(np.fft.rfft(w))
        freqs = np.fft.rfftfreq(len(w), float(t[1] - t[0]))
        k = int(np.argmax(spectrum[1:])) + 1
        out['omega_swing_period_s'] = float(1.0 / freqs[k])
    else:
        out['omega_swing_period_s'] = math.inf
    return out


def open_loop_log(config: Config, excitation: Any, name: str = 'excitation',
                  base: Any = None) -> VelocityLog:
    """
    Run the base of ``config`` open loop on the sequence: a ``VelocityLog`` (no ROS, no bag).

    The command at t_k is applied over [t_k, t_k + dt] after the odometry of t_k is read,
    as in the closed loop of :mod:`fsmc_ros.core.simulation`. ``base``: a plant with the
    velocity base's interface built by the caller (the MuJoCo plant), else the config's.
    """
    from fsmc_ros.core.base import VelocityBase
    from fsmc_ros.core.identify import VelocityLog
    dt = config.scenario.dt
    n = int(round(excitation.duration / dt)) + 1
    t = np.arange(n) * dt
    v_cmd, w_cmd = excitation.commands(t)
    if base is None:
        base = VelocityBase(config.robot, config.base, config.plant, None, dt)
    rows = []
    for k in range(n):
        rows.append(base.odometry(dt if k > 0 else None))
        base.step(float(t[k]), dt, float(v_cmd[k]), float(w_cmd[k]))
    x, y, th, v, w = (np.array(c, dtype=float) for c in zip(*rows))
    return VelocityLog(name, t, v_cmd, w_cmd, v, w, x, y, th)
