"""
Disturbances injected into the plant: kinematic dv, d_omega (eq. 3, 58), dynamic R (eq. 40, 59).

Each channel has a shape active on an open window start < t < end:

``sine``   A sin(f t + phase): the paper's eq. (58)-(59) with f = 1 rad/s, phase = -pi;
``step``   A on the window (a constant bias with start = 0, end = inf);
``noise``  seeded band-limited noise of RMS A: a sum of 32 sinusoids with frequencies
           uniform in (0, bandwidth] Hz and random phases (a deterministic function of t);
``none``   zero.

A scalar evaluation is :func:`disturbance_value` over the channels' table, shared by the
interpreted plant and channels and the compiled loop.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from fsmc_ros.core.mathlib import ARRAY, jitable, SCALAR, table2d
from fsmc_ros.core.params import ChannelParams, DisturbanceParams

NOISE_COMPONENTS = 32
SHAPES = ('none', 'sine', 'step', 'noise')
# Columns of a channel's row in the table of disturbance_value.
SHAPE, AMPLITUDE, START, END, FREQUENCY, PHASE, NOISE_GAIN = range(7)
_ZEROS = (0.0, 0.0, 0.0, 0.0)


@jitable
def disturbance_value(table: Any, omegas: Any, phases: Any, start: float, end: float,
                      t: float, lib: Any = SCALAR) -> tuple[float, float, float, float]:
    """
    (dv [m/s], d_omega [rad/s], R_v [N], R_omega [N*m]) at t [s] from the channel table.

    Channel c, active on its own window table[c, START] < t < table[c, END], has the
    parameters ``table[c, SHAPE..NOISE_GAIN]`` and the noise components ``omegas[c, i]``
    [rad/s], ``phases[c, i]`` [rad]; ``start`` < t < ``end`` bounds all windows. One loop
    and no calls: in compiled code every array passed to a call costs reference counting.
    """
    v0 = v1 = v2 = v3 = 0.0
    if not start < t < end:
        return v0, v1, v2, v3
    for c in range(4):
        shape = table[c, SHAPE]
        if shape == 0.0 or not table[c, START] < t < table[c, END]:
            value = 0.0
        elif shape == 1.0:
            value = table[c, AMPLITUDE] * lib.sin(table[c, FREQUENCY] * t + table[c, PHASE])
        elif shape == 2.0:
            value = table[c, AMPLITUDE] + 0.0 * t
        else:
            value = 0.0 * t
            for i in range(NOISE_COMPONENTS):
                value = value + lib.sin(omegas[c, i] * t + phases[c, i])
            value = table[c, NOISE_GAIN] * value
        if c == 0:
            v0 = value
        elif c == 1:
            v1 = value
        elif c == 2:
            v2 = value
        else:
            v3 = value
    return v0, v1, v2, v3


class Channel:
    """One disturbance channel, evaluated at t [s] (float or array)."""

    def __init__(self, params: ChannelParams) -> None:
        self.params = params
        self.shape = params.shape if params.amplitude != 0.0 else 'none'
        self.amplitude = float(params.amplitude)
        self.start = float(params.start)
        self.end = float(params.end)
        self.frequency = float(params.frequency)
        self.phase = float(params.phase)
        if self.shape == 'noise':
            rng = np.random.default_rng(int(params.seed))
            freqs = rng.uniform(0.0, params.bandwidth, NOISE_COMPONENTS)
            self._omegas = [2.0 * math.pi * float(f) for f in freqs]
            self._phases = [float(p) for p in rng.uniform(0.0, 2.0 * math.pi, NOISE_COMPONENTS)]
            self._noise_gain = self.amplitude * math.sqrt(2.0 / NOISE_COMPONENTS)
        else:
            self._omegas = [0.0] * NOISE_COMPONENTS
            self._phases = [0.0] * NOISE_COMPONENTS
            self._noise_gain = 0.0
        self.row = [float(SHAPES.index(self.shape)), self.amplitude, self.start, self.end,
                    self.frequency, self.phase, self._noise_gain]

    @functools.cached_property
    def _tables(self) -> tuple[dict[Any, float], dict[Any, float], dict[Any, float]]:
        # This channel alone, as row 0 of a table of disturbance_value (built when first
        # evaluated on a float: the compiled loop takes Disturbance.arrays instead).
        return (table2d([self.row] + [[0.0] * 7] * 3),
                table2d([self._omegas] + [[0.0] * NOISE_COMPONENTS] * 3),
                table2d([self._phases] + [[0.0] * NOISE_COMPONENTS] * 3))

    def __call__(self, t: Any) -> Any:
        """Disturbance value at t (0 outside the window)."""
        if self.shape == 'none':
            return 0.0 * t
        if not isinstance(t, np.ndarray):
            return disturbance_value(*self._tables, -math.inf, math.inf, t)[0]
        lib = ARRAY
        on = (t > self.start) & (t < self.end)
        if self.shape == 'sine':
            value = self.amplitude * lib.sin(self.frequency * t + self.phase)
        elif self.shape == 'step':
            value = self.amplitude + 0.0 * t
        else:
            value = 0.0 * t
            for w, ph in zip(self._omegas, self._phases):
                value = value + lib.sin(w * t + ph)
            value = self._noise_gain * value
        return value * on


class Disturbance:
    """The four channels together: ``(dv, d_omega, R_v, R_omega) = d(t)``."""

    def __init__(self, params: DisturbanceParams = DisturbanceParams()) -> None:
        self.params = params
        self.dv = Channel(params.dv)
        self.domega = Channel(params.domega)
        self.r_v = Channel(params.r_v)
        self.r_omega = Channel(params.r_omega)
        channels = [c for c in (self.dv, self.domega, self.r_v, self.r_omega)
                    if c.shape != 'none']
        self.active = bool(channels)
        # Outside [start, end] of every channel the value is known to be zero.
        self.start = min((c.start for c in channels), default=math.inf)
        self.end = max((c.end for c in channels), default=-math.inf)
        all4 = (self.dv, self.domega, self.r_v, self.r_omega)
        # The arguments of disturbance_value as arrays, for the compiled loop.
        self.arrays = (np.array([c.row for c in all4], dtype=float),
                       np.array([c._omegas for c in all4], dtype=float),
                       np.array([c._phases for c in all4], dtype=float), self.start, self.end)

    @functools.cached_property
    def tables(self) -> tuple[Any, ...]:
        """Return the arguments of disturbance_value as dicts (the interpreted plant's)."""
        all4 = (self.dv, self.domega, self.r_v, self.r_omega)
        return (table2d(c.row for c in all4), table2d(c._omegas for c in all4),
                table2d(c._phases for c in all4), self.start, self.end)

    def __call__(self, t: Any) -> tuple[Any, Any, Any, Any]:
        """(dv [m/s], d_omega [rad/s], R_v [N], R_omega [N*m]) at t [s]."""
        if not isinstance(t, np.ndarray):
            return disturbance_value(*self.tables, t)
        return self.dv(t), self.domega(t), self.r_v(t), self.r_omega(t)
