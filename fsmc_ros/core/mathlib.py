"""
Elementary functions for one code path over Python floats and numpy arrays.

The control laws and the plant are written once against a small namespace ``lib``: with
:data:`SCALAR` they run on Python floats (fast in a per-step loop, used by the nodes and the
single simulation); with :data:`ARRAY` on numpy arrays (vectorised analysis).

The functions marked :func:`jitable` are also compiled by numba into the closed-loop kernel
(:mod:`fsmc_ros.core.kernel`): there ``lib`` is :data:`SCALAR`, a module object, which numba
resolves to the same libm calls, and the parameter sets are named tuples with the fields of
the dataclasses. The interpreted and the compiled loop thus run one source.
"""

from __future__ import annotations

import math
from types import ModuleType, SimpleNamespace
from typing import Any
from collections.abc import Callable, Iterable

import numpy as np

TWO_PI = 2.0 * math.pi

# A module (not a namespace) so that numba can resolve ``lib.cos`` in compiled code.
SCALAR = ModuleType('fsmc_ros.core.mathlib.scalar')
SCALAR.__dict__.update(
    name='scalar', cos=math.cos, sin=math.sin, atan2=math.atan2, atan=math.atan,
    sqrt=math.sqrt, fabs=abs, copysign=math.copysign, minimum=min, maximum=max,
    tanh=math.tanh, exp=math.exp, floor=math.floor, isfinite=math.isfinite,
    where=lambda cond, a, b: a if cond else b,
)

ARRAY = SimpleNamespace(
    name='array', cos=np.cos, sin=np.sin, atan2=np.arctan2, atan=np.arctan, sqrt=np.sqrt,
    fabs=np.abs, copysign=np.copysign, minimum=np.minimum, maximum=np.maximum, tanh=np.tanh,
    exp=np.exp, floor=np.floor, isfinite=np.isfinite, where=np.where,
)


# Functions that the compiled kernel calls (registered with numba by core/kernel.py).
JITABLE: list[Callable[..., Any]] = []


def jitable(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Mark a scalar-and-array function as compiled into the kernel; return it unchanged."""
    JITABLE.append(fn)
    return fn


def table2d(rows: Iterable[Iterable[float]]) -> dict[tuple[int, int], float]:
    """
    Rows of floats as a table indexed ``table[i, j]`` in Python, as a 2-D array is compiled.

    The jitable functions index tables with ``[i, j]`` (in compiled code a row view costs
    reference counting); interpreted, a dict keyed by (i, j) is the fastest such table.
    """
    return {(i, j): float(v) for i, row in enumerate(rows) for j, v in enumerate(row)}


@jitable
def sig(x: Any, a: float, lib: SimpleNamespace = SCALAR) -> Any:
    """Return the sign-preserving power |x|^a sign(x) (DESIGN.md §3 reading of x^(q/p))."""
    return lib.copysign(lib.fabs(x) ** a, x)


@jitable
def wrap_angle(a: Any) -> Any:
    """Wrap an angle into (-pi, pi] [rad]; works on floats and arrays alike."""
    return math.pi - (math.pi - a) % TWO_PI


@jitable
def wrap_angle_scalar(a: float) -> float:
    """
    :func:`wrap_angle` of a float, bit for bit, without the remainder when it is exact.

    With 0 < pi - a < 2 pi the remainder ``(pi - a) % 2 pi`` is ``pi - a`` itself (fmod is
    exact and keeps the sign), so it is skipped: one libm call fewer per step of the control
    loop, where the heading error is as a rule already in (-pi, pi).
    """
    r = math.pi - a
    if not 0.0 < r < TWO_PI:
        r = r % TWO_PI
    return math.pi - r


# ``lib.wrap_angle``: the scalar path skips the remainder where it changes nothing.
SCALAR.wrap_angle = wrap_angle_scalar
ARRAY.wrap_angle = wrap_angle


@jitable
def sat(x: Any, limit: Any, lib: SimpleNamespace = SCALAR) -> Any:
    """Clamp x into [-limit, limit]."""
    return lib.minimum(lib.maximum(x, -limit), limit)
