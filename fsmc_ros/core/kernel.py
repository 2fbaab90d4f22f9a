"""
The compiled closed loop: the laws, limits, plant, disturbances and fuzzy lookup in one loop.

numba compiles the :func:`fsmc_ros.core.mathlib.jitable` functions of the core (the same
functions the interpreted controllers, the torque robot and the velocity base run, with
``lib`` = ``SCALAR``) into
:func:`run_serial` and :func:`run_parallel`, which advance whole runs: the single simulation
is one run of :func:`run_serial`, a batch is many (over threads with ``prange`` in
:func:`run_parallel`); a study runs each torque-robot run with all its laws at once
(:func:`run_laws_serial`, :func:`run_laws_parallel`), each law's series that of its own
run bit for bit. Without fastmath the compiled arithmetic is IEEE-exact and the libm
calls are glibc's, so a compiled run equals the interpreted one bit for bit.

The compile cache lives in :func:`fsmc_ros.core.cache.numba_cache_dir`, in a sub-directory
named by a digest of the package version and of the sources compiled in (numba itself
checks only the file of the entry point; :func:`fsmc_ros.core.compiled.kernel_cache_dir`).
An unwritable cache compiles in memory. Which loop a command runs on a cold cache, and
what it says meanwhile: :mod:`fsmc_ros.core.compiled` (doc/first_run.md).
"""

from __future__ import annotations

import collections
import dataclasses
import importlib.abc
import math
import os
import sys
from typing import Any

import numpy as np

from fsmc_ros.core import cache as _cache, compiled as _compiled
from fsmc_ros.core import disturbance as _disturbance, dynamic as _dynamic, fuzzy as _fuzzy
from fsmc_ros.core import kinematic as _kinematic, laws as _laws, limits as _limits
from fsmc_ros.core import base as _base, mathlib as _mathlib, metric_passes as _passes
from fsmc_ros.core import plant as _plant
from fsmc_ros.core.base import K, MEMORY, ODOM_THETA, ODOM_X, ODOM_Y
from fsmc_ros.core.base import velocity_base_odometry, velocity_base_step
from fsmc_ros.core.disturbance import disturbance_value
from fsmc_ros.core.dynamic import dynamic_step
from fsmc_ros.core.kinematic import kinematic_step, STATE_SIZE
from fsmc_ros.core.mathlib import SCALAR
from fsmc_ros.core.limits import controller_limits
from fsmc_ros.core.params import (BaseParams, DynamicParams, KinematicParams, LimitParams,
                                  RobotParams)
from fsmc_ros.core.plant import EVALUATE, RECORD, REPLAY, torque_plant_step

# The modules compiled in (their files and this one name the cache: compiled.SOURCE_FILES).
_SOURCES = (_mathlib, _laws, _kinematic, _dynamic, _limits, _plant, _disturbance, _fuzzy,
            _base, _passes)

BASE_CACHE_DIR = _cache.numba_cache_dir()
if 'NUMBA_CACHE_DIR' not in os.environ:
    os.environ['NUMBA_CACHE_DIR'] = str(BASE_CACHE_DIR)  # read by numba at import
CACHE_DIR = _compiled.CACHE_DIR
# An unwritable cache directory is no error: the kernel is then compiled in memory.
CACHE_ENABLED = _cache.writable_dir(CACHE_DIR)

import numba  # noqa: E402  (after NUMBA_CACHE_DIR is set)
from numba.extending import register_jitable  # noqa: E402

numba.config.CACHE_DIR = str(CACHE_DIR)


class _NoScipyLinalg(importlib.abc.MetaPathFinder):
    """An import finder that refuses ``scipy.linalg`` (installed for one import only)."""

    def find_spec(self, name: str, path: Any = None, target: Any = None) -> None:
        """Refuse scipy.linalg; leave every other module to the next finders."""
        if name == 'scipy.linalg':
            raise ImportError('scipy.linalg: not needed by the compiled loop')
        return None


def _import_numba_arraymath() -> None:
    """
    Import numba's array maths without its BLAS probe (~0.1-0.2 s of ``import scipy.linalg``).

    numba imports ``numba.np.arraymath`` when its CPU target first loads (the first call of
    the kernel, even from the cache), and that module imports ``scipy.linalg`` at once to
    check for BLAS. The kernel calls no BLAS: with scipy.linalg refused during this one
    import, numba only falls back to its own inner product in ``np.correlate``/``convolve``;
    ``np.dot`` and ``np.linalg`` still import scipy.linalg when a function using them is
    compiled. Nothing is refused when scipy.linalg is already imported.
    """
    if 'scipy.linalg' in sys.modules or 'numba.np.arraymath' in sys.modules:
        return
    finder = _NoScipyLinalg()
    sys.meta_path.insert(0, finder)
    try:
        import numba.np.arraymath  # noqa: F401
    finally:
        sys.meta_path.remove(finder)


_import_numba_arraymath()
# The plant step is inlined into the loop: as a call, each array it takes (the tables, the
# disturbance trace) costs reference counting per step. So is the kinematic step: as a call
# the loop ran 10-12 % slower (best of 300 kernel calls, alternating processes), although
# it compiles 6 s faster. The fuzzy lookup and the velocity base are calls: inlined, numba
# types their code again at every call site, and the loop ran no faster.
_INLINE = {'torque_plant_step', 'trace_load', 'trace_store', 'kinematic_step', 'dynamic_step'}
# The disturbance (a loop, inlined it trips numba's IR checks) allocates nothing: compiled
# without the runtime, the arrays it reads cost no reference counting either.
_NO_NRT = {'disturbance_value'}
for _fn in _mathlib.JITABLE:
    if _fn.__name__ in _NO_NRT:
        register_jitable(_nrt=False)(_fn)
    else:
        register_jitable(inline='always' if _fn.__name__ in _INLINE else 'never')(_fn)


def _gains(name: str, cls: Any) -> Any:
    """Return a named tuple class with the numeric fields of a parameter dataclass."""
    fields = [f.name for f in dataclasses.fields(cls)
              if f.metadata and not f.metadata['choices']]
    return collections.namedtuple(name, fields, module=__name__)


# The parameter sets as numba sees them: named tuples with the dataclasses' field names.
KinematicGains = _gains('KinematicGains', KinematicParams)
LimitGains = _gains('LimitGains', LimitParams)
RobotGains = _gains('RobotGains', RobotParams)
DynamicGains = _gains('DynamicGains', DynamicParams)
BaseGains = _gains('BaseGains', BaseParams)


def gains(params: Any, cls: Any) -> Any:
    """Convert a parameter dataclass to its named tuple (floats)."""
    return cls(*(float(getattr(params, f)) for f in cls._fields))


N_SIGNALS = 39  # len(simulation.SIGNALS) + len(simulation.TRUTH_SIGNALS)
TORQUE, VELOCITY = 0, 1  # plant.model codes
PHI_R, PHI_L = 6, 7  # the wheel angles' indices in the row (simulation.SIGNALS)


def _jit(parallel: bool = False, nrt: bool = True) -> Any:
    # error_model='numpy': a division by zero gives IEEE inf/nan (no Python check per
    # division); the interpreted path would raise instead, in runs that diverge anyway.
    return numba.njit(cache=CACHE_ENABLED, parallel=parallel, nogil=True,
                      error_model='numpy', _nrt=nrt)


@register_jitable
def _records_wheel_angles(select: Any) -> bool:
    """Whether ``select`` records a wheel angle (they feed nothing else: else not integrated)."""
    found = False
    for j in range(select.shape[0]):
        found = found or select[j] == PHI_R or select[j] == PHI_L
    return found


@register_jitable(inline='always')
def _disturbance_at(t: float, t_known: float, d_known: Any, table: Any, omegas: Any,
                    phases: Any, start: float, end: float) -> Any:
    """
    Return the disturbance at t: the value known from the previous step, zero off its window.

    The disturbance is a function of t alone, so a value evaluated at the end of the
    previous step is not evaluated again; outside every window it is what
    ``disturbance_value`` returns there.
    """
    if t == t_known:
        return d_known
    if not start < t < end:
        return (0.0, 0.0, 0.0, 0.0)
    return disturbance_value(table, omegas, phases, start, end, t, SCALAR)


if len(_base.COEFFICIENTS) != 49:  # the literal tuple of _step_coefficients below
    raise ImportError(f'kernel: _step_coefficients reads 49 base coefficients, '
                      f'base.COEFFICIENTS has {len(_base.COEFFICIENTS)}')


@register_jitable(inline='always')
def _step_coefficients(coef: Any) -> Any:
    """Return the tuple velocity_base_step takes, from a row of base.base_coefficients."""
    return (int(coef[0]), coef[1], int(coef[2]), int(coef[3]), coef[4], coef[5], coef[6],
            coef[7], coef[8], coef[9], coef[10], coef[11], coef[12], coef[13], coef[14],
            coef[15], coef[16], coef[17], coef[18], coef[19], coef[20], coef[21], coef[22],
            coef[23], coef[24], coef[25], coef[26], coef[27], coef[28], coef[29], coef[30],
            coef[31], coef[32], coef[33], coef[34], coef[35], coef[36], coef[37], coef[38],
            coef[39], coef[40], coef[41], coef[42], coef[43], coef[44], coef[45],
            coef[46], coef[47], coef[48])


@register_jitable(inline='always')
def _fill_row(row: Any, t: float, x: float, y: float, theta: float, v: float, omega: float,
              phi_r: float, phi_l: float, x_r: float, y_r: float, th_r: float, v_r: float,
              w_r: float, ko: Any, d: Any) -> None:
    """Write a step's measured state, reference, kinematic outputs and disturbance to ``row``."""
    row[0], row[1], row[2], row[3], row[4], row[5], row[6], row[7] = (
        t, x, y, theta, v, omega, phi_r, phi_l)
    row[8], row[9], row[10], row[11], row[12] = x_r, y_r, th_r, v_r, w_r
    row[13], row[14], row[15], row[16], row[17] = ko[2], ko[3], ko[4], ko[5], ko[6]
    row[18], row[19], row[20], row[21], row[22] = ko[7], ko[8], ko[9], ko[0], ko[1]
    row[29], row[30], row[31], row[32] = d[0], d[1], d[2], d[3]
    row[33], row[34], row[35] = ko[11], ko[12], ko[13]


@_jit(nrt=False)
def _run_one_steps(out: Any, select: Any, refs: Any, x0: Any, noise_on: bool, noise: Any,
                   sigma_xy: float, sigma_theta: float, model: int, law: int, kp: Any,
                   lp: Any, rp: Any, dp: Any, bp: Any, rows: Any, grid: Any, mass: float,
                   inertia: float, substeps: int, table: Any, omegas: Any, phases: Any,
                   start: float, end: float, coef: Any, n: int, dt: float, row: Any,
                   kin: Any, lim: Any, dyn: Any, bst: Any, mem: Any, set_points: Any,
                   trace: Any) -> None:
    """
    Run the steps of :func:`run_one` on the work arrays it allocated and set.

    The work arrays: the row, the controllers' states, the velocity base's truth, memory
    and set points, and an unread trace for the plant step (its disturbance is evaluated).

    Compiled without numba's runtime: nothing is allocated here, and the arrays passed to
    the functions of the step cost no reference counting (30 % of a step otherwise).
    """
    zero = 0.0 * x0[0]
    state = (x0[0], x0[1], x0[2], 0.0 + zero, 0.0 + zero, zero, zero)
    bcoef = _step_coefficients(coef)
    truth = coef[18] != 0.0
    t_known, d_known = np.nan, (0.0, 0.0, 0.0, 0.0)   # (_disturbance_at)
    wheel_angles = _records_wheel_angles(select)
    for k in range(n + 1):
        t = k * dt
        if model == VELOCITY:
            x, y, theta, v, omega = velocity_base_odometry(bst, mem, dt, k > 0, coef[10],
                                                           truth, rp, SCALAR)
            phi_r, phi_l = bst[5], bst[6]
        else:
            x, y, theta, v, omega, phi_r, phi_l = state
        if noise_on:
            x = x + sigma_xy * noise[k, 0]
            y = y + sigma_xy * noise[k, 1]
            theta = theta + sigma_theta * noise[k, 2]
        x_r, y_r, th_r, v_r, w_r = refs[0, k], refs[1, k], refs[2, k], refs[3, k], refs[4, k]
        ko = kinematic_step(law, kin, lim, t, dt, x, y, theta, v, omega, x_r, y_r, th_r, v_r,
                            w_r, False, 0.0, kp, lp, rp, rows, grid, SCALAR)
        d = _disturbance_at(t, t_known, d_known, table, omegas, phases, start, end)
        _fill_row(row, t, x, y, theta, v, omega, phi_r, phi_l, x_r, y_r, th_r, v_r, w_r, ko,
                  d)
        if model == VELOCITY:
            row[23], row[24], row[25], row[26], row[27], row[28] = (
                zero, zero, ko[0] - v, ko[1] - omega, zero, zero)
            row[36], row[37], row[38] = bst[0], bst[1], bst[2]
        else:
            do = dynamic_step(dyn, dt, ko[0], ko[1], v, omega, dp, rp, SCALAR)
            row[23], row[24], row[25], row[26], row[27], row[28] = (
                do[4], do[5], do[2], do[3], do[0], do[1])
        for j in range(select.shape[0]):
            out[j, k] = row[select[j]]
        if k < n:
            if model == VELOCITY:
                t_known, d_known = velocity_base_step(
                    bst, mem, set_points, t, dt, ko[0], ko[1], rp, bp, bcoef, True, table,
                    omegas, phases, start, end, t, d, SCALAR)
            else:
                state, t_known, d_known = torque_plant_step(
                    state, t, dt, row[27], row[28], rp, mass, inertia, substeps, table,
                    omegas, phases, start, end, t, d, trace, k, EVALUATE, wheel_angles,
                    SCALAR)


@_jit()
def run_one(out: Any, select: Any, refs: Any, x0: Any, noise_on: bool, noise: Any,
            sigma_xy: float, sigma_theta: float, model: int, law: int, kp: Any, lp: Any,
            rp: Any, dp: Any, bp: Any, rows: Any, grid: Any, mass: float, inertia: float,
            substeps: int, table: Any, omegas: Any, phases: Any, start: float, end: float,
            coef: Any, n: int, dt: float) -> None:
    """
    One closed-loop run of steps 0..n into ``out[j, k]`` = signal ``select[j]`` at step k.

    The step sequences of :func:`fsmc_ros.core.simulation.closed_loop` (torque robot) and
    ``closed_loop_velocity`` (velocity base, ``coef`` from ``base.base_coefficients``): at
    t_k = k dt the controllers see the (noisy) measured state, then the plant integrates
    over [t_k, t_k + dt] with the command held.
    """
    row = np.empty(N_SIGNALS)
    kin = np.zeros(STATE_SIZE)
    kin[0] = kp.g_hat_init
    lim = np.zeros(2)
    dyn = np.zeros(5)
    zero = 0.0 * x0[0]
    # The velocity base: truth, memory and set points (base.VelocityBase.reset).
    bst = np.array([x0[0], x0[1], x0[2], zero, zero, zero, zero])
    mem = np.full(MEMORY, zero)
    mem[K] = 0.0
    mem[ODOM_X], mem[ODOM_Y], mem[ODOM_THETA] = x0[0], x0[1], x0[2]
    set_points = np.zeros((max(int(coef[3]), 1), 2))
    _run_one_steps(out, select, refs, x0, noise_on, noise, sigma_xy, sigma_theta, model, law,
                   kp, lp, rp, dp, bp, rows, grid, mass, inertia, substeps, table, omegas,
                   phases, start, end, coef, n, dt, row, kin, lim, dyn, bst, mem, set_points,
                   np.zeros((1, 1, 4)))


@_jit()
def run_serial(out: Any, select: Any, refs: Any, x0: Any, noise_on: Any, noise: Any,
               sigma_xy: Any, sigma_theta: Any, model: int, law: int, kp: Any, lp: Any,
               rp: Any, dp: Any, bp: Any, rows: Any, grid: Any, mass: Any, inertia: Any,
               substeps: int, table: Any, omegas: Any, phases: Any, start: Any, end: Any,
               coef: Any, n: int, dt: float) -> None:
    """Run i = 0..N-1 one after the other into ``out[i]`` (per-run arrays indexed by i)."""
    for i in range(x0.shape[0]):
        run_one(out[i], select, refs, x0[i], noise_on[i], noise[i], sigma_xy[i],
                sigma_theta[i], model, law, kp, lp, rp, dp, bp, rows, grid, mass[i],
                inertia[i], substeps, table[i], omegas[i], phases[i], start[i], end[i], coef[i],
                n, dt)


@_jit(parallel=True)
def run_parallel(out: Any, select: Any, refs: Any, x0: Any, noise_on: Any, noise: Any,
                 sigma_xy: Any, sigma_theta: Any, model: int, law: int, kp: Any, lp: Any,
                 rp: Any, dp: Any, bp: Any, rows: Any, grid: Any, mass: Any, inertia: Any,
                 substeps: int, table: Any, omegas: Any, phases: Any, start: Any, end: Any,
                 coef: Any, n: int, dt: float) -> None:
    """:func:`run_serial` with the runs spread over numba's threads (``prange``)."""
    for i in numba.prange(x0.shape[0]):
        run_one(out[i], select, refs, x0[i], noise_on[i], noise[i], sigma_xy[i],
                sigma_theta[i], model, law, kp, lp, rp, dp, bp, rows, grid, mass[i],
                inertia[i], substeps, table[i], omegas[i], phases[i], start[i], end[i], coef[i],
                n, dt)


@_jit(nrt=False)
def _run_laws_steps(out: Any, select: Any, refs: Any, x0: Any, noise_on: bool, noise: Any,
                    sigma_xy: float, sigma_theta: float, laws: Any, kp: Any, lp: Any, rp: Any,
                    dp: Any, rows: Any, grid: Any, mass: float, inertia: float, substeps: int,
                    table: Any, omegas: Any, phases: Any, start: float, end: float, n: int,
                    dt: float, trace: Any, row: Any, kin: Any, lim: Any, dyn: Any,
                    states: Any) -> None:
    """
    Run the steps of :func:`run_laws` on the work arrays it allocated and set.

    Each law's step is that of :func:`_run_one_steps` (torque robot), in the same order of
    operations; only the laws' steps are interleaved: every law's kinematic step, then
    every law's torques, then every law's plant step. The laws' chains do not depend on
    each other, so the processor overlaps one law's libm calls with another's arithmetic.
    The disturbance is evaluated once per time for all laws: law 0 records the plant's
    values of the step in ``trace[0]``, the others replay them.
    """
    zero = 0.0 * x0[0]
    count = laws.shape[0]
    for j in range(count):
        states[j, 0], states[j, 1], states[j, 2] = x0[0], x0[1], x0[2]
        states[j, 3], states[j, 4] = 0.0 + zero, 0.0 + zero
        states[j, 5], states[j, 6] = zero, zero
    t_known, d_known = np.nan, (0.0, 0.0, 0.0, 0.0)
    wheel_angles = _records_wheel_angles(select)
    for k in range(n + 1):
        t = k * dt
        d = _disturbance_at(t, t_known, d_known, table, omegas, phases, start, end)
        x_r, y_r, th_r, v_r, w_r = refs[0, k], refs[1, k], refs[2, k], refs[3, k], refs[4, k]
        for j in range(count):
            x, y, theta = states[j, 0], states[j, 1], states[j, 2]
            v, omega = states[j, 3], states[j, 4]
            if noise_on:
                x = x + sigma_xy * noise[k, 0]
                y = y + sigma_xy * noise[k, 1]
                theta = theta + sigma_theta * noise[k, 2]
            ko = kinematic_step(laws[j], kin[j], lim[j], t, dt, x, y, theta, v, omega, x_r,
                                y_r, th_r, v_r, w_r, False, 0.0, kp, lp, rp, rows, grid,
                                SCALAR)
            _fill_row(row[j], t, x, y, theta, v, omega, states[j, 5], states[j, 6], x_r, y_r,
                      th_r, v_r, w_r, ko, d)
        for j in range(count):
            r = row[j]
            do = dynamic_step(dyn[j], dt, r[21], r[22], r[4], r[5], dp, rp, SCALAR)
            r[23], r[24], r[25], r[26], r[27], r[28] = do[4], do[5], do[2], do[3], do[0], do[1]
            for i in range(select.shape[0]):
                out[j, i, k] = r[select[i]]
        if k < n:
            for j in range(count):
                state = (states[j, 0], states[j, 1], states[j, 2], states[j, 3], states[j, 4],
                         states[j, 5], states[j, 6])
                state, t_next, d_next = torque_plant_step(
                    state, t, dt, row[j, 27], row[j, 28], rp, mass, inertia, substeps, table,
                    omegas, phases, start, end, t, d, trace, 0, RECORD if j == 0 else REPLAY,
                    wheel_angles, SCALAR)
                (states[j, 0], states[j, 1], states[j, 2], states[j, 3], states[j, 4],
                 states[j, 5], states[j, 6]) = state
            t_known, d_known = t_next, d_next


@_jit()
def run_laws(out: Any, select: Any, refs: Any, x0: Any, noise_on: bool, noise: Any,
             sigma_xy: float, sigma_theta: float, laws: Any, kp: Any, lp: Any, rp: Any,
             dp: Any, rows: Any, grid: Any, mass: float, inertia: float, substeps: int,
             table: Any, omegas: Any, phases: Any, start: float, end: float, n: int,
             dt: float) -> None:
    """
    One torque-robot run with every law of ``laws`` (LAW_CODES): ``out[j, i, k]``.

    ``out[j]`` equals ``out`` of :func:`run_one` with law ``laws[j]`` and the same run
    bit for bit (the laws share all gains but the law, as in a study).
    """
    count = laws.shape[0]
    row = np.zeros((count, N_SIGNALS))
    kin = np.zeros((count, STATE_SIZE))
    for j in range(count):
        kin[j, 0] = kp.g_hat_init
    lim = np.zeros((count, 2))
    dyn = np.zeros((count, 5))
    states = np.zeros((count, 7))
    trace = np.zeros((1, 3 * substeps + 1, 4))
    _run_laws_steps(out, select, refs, x0, noise_on, noise, sigma_xy, sigma_theta, laws, kp,
                    lp, rp, dp, rows, grid, mass, inertia, substeps, table, omegas, phases,
                    start, end, n, dt, trace, row, kin, lim, dyn, states)


@_jit()
def run_laws_serial(out: Any, select: Any, refs: Any, x0: Any, noise_on: Any, noise: Any,
                    sigma_xy: Any, sigma_theta: Any, laws: Any, kp: Any, lp: Any, rp: Any,
                    dp: Any, rows: Any, grid: Any, mass: Any, inertia: Any, substeps: int,
                    table: Any, omegas: Any, phases: Any, start: Any, end: Any, n: int,
                    dt: float) -> None:
    """:func:`run_laws` for runs i = 0..N-1 one after the other, into ``out[i]``."""
    for i in range(x0.shape[0]):
        run_laws(out[i], select, refs, x0[i], noise_on[i], noise[i], sigma_xy[i],
                 sigma_theta[i], laws, kp, lp, rp, dp, rows, grid, mass[i], inertia[i],
                 substeps, table[i], omegas[i], phases[i], start[i], end[i], n, dt)


@_jit(parallel=True)
def run_laws_parallel(out: Any, select: Any, refs: Any, x0: Any, noise_on: Any, noise: Any,
                      sigma_xy: Any, sigma_theta: Any, laws: Any, kp: Any, lp: Any, rp: Any,
                      dp: Any, rows: Any, grid: Any, mass: Any, inertia: Any, substeps: int,
                      table: Any, omegas: Any, phases: Any, start: Any, end: Any, n: int,
                      dt: float) -> None:
    """:func:`run_laws_serial` with the runs spread over numba's threads (``prange``)."""
    for i in numba.prange(x0.shape[0]):
        run_laws(out[i], select, refs, x0[i], noise_on[i], noise[i], sigma_xy[i],
                 sigma_theta[i], laws, kp, lp, rp, dp, rows, grid, mass[i], inertia[i],
                 substeps, table[i], omegas[i], phases[i], start[i], end[i], n, dt)


@_jit()
def replay_base(out: Any, v_cmd: Any, w_cmd: Any, rp: Any, bp: Any, coef: Any, dt: float,
                pose: Any) -> None:
    """
    Replay commands through the velocity base from rest: out[0..4, k] = odometry x, y, th, v, w.

    The open loop of ``fsmc identify`` and ``fsmc sim --replay`` (core/identify.py): the
    base step of the closed loop with the logged commands ``v_cmd``, ``w_cmd`` held over each
    odometry period ``dt``, no disturbance, from the pose ``pose`` = (x, y, theta) [m, m,
    rad] (the world-frame drift depends on the heading); ``coef`` from
    ``base.base_coefficients``.
    """
    bcoef = _step_coefficients(coef)
    truth = coef[18] != 0.0
    bst = np.zeros(7)
    mem = np.zeros(MEMORY)
    bst[0], bst[1], bst[2] = pose[0], pose[1], pose[2]
    mem[ODOM_X], mem[ODOM_Y], mem[ODOM_THETA] = pose[0], pose[1], pose[2]
    set_points = np.zeros((max(int(coef[3]), 1), 2))
    table = np.zeros((4, 7))
    omegas = np.zeros((4, 32))
    phases = np.zeros((4, 32))
    d0 = (0.0, 0.0, 0.0, 0.0)
    for k in range(v_cmd.shape[0]):
        x, y, th, v, w = velocity_base_odometry(bst, mem, dt, k > 0, coef[10], truth, rp,
                                                SCALAR)
        out[0, k], out[1, k], out[2, k], out[3, k], out[4, k] = x, y, th, v, w
        velocity_base_step(bst, mem, set_points, k * dt, dt, v_cmd[k], w_cmd[k], rp, bp,
                           bcoef, False, table, omegas, phases, math.inf, -math.inf,
                           math.nan, d0, SCALAR)


# The metrics' passes over a run's samples (fsmc_ros.core.metric_passes), compiled as written.
# a call, not inlined by numba: its inliner warned about the conditional expression
# (NumbaIRAssumptionWarning)
register_jitable(inline='never')(_passes.position_error)
error_pass = _jit()(_passes.error_pass)
series_pass = _jit(nrt=False)(_passes.series_pass)
series_pass4 = _jit(nrt=False)(_passes.series_pass4)
effort_pass = _jit(nrt=False)(_passes.effort_pass)


def set_threads(threads: int) -> int:
    """Use at most ``threads`` threads in :func:`run_parallel`; return the number used."""
    n = max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS))
    numba.set_num_threads(n)
    return n


def model_arguments(config: Any, fuzzy_gain: Any) -> tuple[Any, ...]:
    """(model, law, kp, lp, rp, dp, bp, rows, grid) of a Config for the kernel."""
    return (VELOCITY if config.plant.model == 'velocity' else TORQUE,
            _kinematic.LAW_CODES[config.kinematic.law],
            gains(config.kinematic, KinematicGains),
            gains(controller_limits(config), LimitGains), gains(config.robot, RobotGains),
            gains(config.dynamic, DynamicGains), gains(config.base, BaseGains),
            np.ascontiguousarray(fuzzy_gain.table, dtype=float), fuzzy_gain.lookup)


__all__ = ['CACHE_DIR', 'CACHE_ENABLED', 'effort_pass', 'error_pass', 'gains',
           'model_arguments', 'replay_base', 'run_laws', 'run_laws_parallel',
           'run_laws_serial', 'run_one', 'run_parallel', 'run_serial', 'series_pass',
           'series_pass4', 'set_threads']
