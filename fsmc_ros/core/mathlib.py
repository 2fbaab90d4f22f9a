"""
Elementary functions for one code path over Python floats and numpy arrays.

The control laws and the plant are written once against a small namespace ``lib``: with
:data:`SCALAR` they run on Python floats (fast in a per-step loop, used by the nodes and the
single simulation); with :data:`ARRAY` on numpy arrays (all runs of a batch advance
together, used by the Monte-Carlo study).
"""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import numpy as np

TWO_PI = 2.0 * math.pi

SCALAR = SimpleNamespace(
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


def sig(x: Any, a: float, lib: SimpleNamespace = SCALAR) -> Any:
    """Return the sign-preserving power |x|^a sign(x) (DESIGN.md §3 reading of x^(q/p))."""
    return lib.copysign(lib.fabs(x) ** a, x)


def wrap_angle(a: Any) -> Any:
    """Wrap an angle into (-pi, pi] [rad]; works on floats and arrays alike."""
    return math.pi - (math.pi - a) % TWO_PI


def sat(x: Any, limit: Any, lib: SimpleNamespace = SCALAR) -> Any:
    """Clamp x into [-limit, limit]."""
    return lib.minimum(lib.maximum(x, -limit), limit)
