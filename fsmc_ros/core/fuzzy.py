"""
The fuzzy system of Sec. 3.3: inputs s2 and s2_dot, output G, five sets, five rules.

The system is built with scikit-fuzzy (:meth:`FuzzyGain.skfuzzy_system`). Scikit-fuzzy's
``ControlSystemSimulation.compute`` costs milliseconds per call, too slow for a 1 kHz loop,
so the loop evaluates a precomputed control surface: the same Mamdani inference (min
activation, max aggregation, centroid defuzzification over the same membership arrays) done
once, vectorised, on a regular grid of (s2, s2_dot), then interpolated bilinearly. The tests
check the surface against ``ControlSystemSimulation``.

Membership functions (the paper shows them only in its Fig. 3-5): on each universe [-r, r],
triangles NL = (-r, -r, -r/2), NM = (-r, -r/2, 0), Z = (-r/2, 0, r/2), PM = (0, r/2, r),
PL = (r/2, r, r); inputs beyond the universe are clipped to its edge. Rules: the five
diagonal rules "if s2 is X and s2_dot is X then G is X". When s2 and s2_dot have opposite
signs beyond the Z set, no rule fires and G = 0 (DESIGN.md §3), where scikit-fuzzy leaves
the output undefined.

Where the firing strength first becomes positive the Mamdani output jumps (from 0 to the
centroid of a weakly clipped set); the bilinear surface turns that jump into a ramp one grid
cell wide. Everywhere else it is accurate to well under 1 % of the output range.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import numpy as np

from fsmc_ros.core.mathlib import jitable, table2d
from fsmc_ros.core.params import FuzzyParams

TERMS = ('NL', 'NM', 'Z', 'PM', 'PL')
# Breakpoints of the five triangles on the unit universe [-1, 1].
_UNIT_SETS = ((-1.0, -1.0, -0.5), (-1.0, -0.5, 0.0), (-0.5, 0.0, 0.5), (0.0, 0.5, 1.0),
              (0.5, 1.0, 1.0))


def _trimf(u: np.ndarray, abc: tuple[float, float, float]) -> np.ndarray:
    """
    Triangular membership on ``u``: ``skfuzzy.trimf(u, abc)``, the same operations.

    Written out so that building the surface on a cold cache does not import scikit-fuzzy
    (0.5 s, more than the build); the tests hold it equal to scikit-fuzzy's bit for bit.
    """
    a, b, c = (float(v) for v in abc)
    y = np.zeros(len(u))
    if a != b:
        idx = np.nonzero(np.logical_and(a < u, u < b))[0]
        y[idx] = (u[idx] - a) / float(b - a)
    if b != c:
        idx = np.nonzero(np.logical_and(b < u, u < c))[0]
        y[idx] = (c - u[idx]) / float(c - b)
    y[np.nonzero(u == b)] = 1
    return y


def _memberships(universe: np.ndarray, r: float) -> list[np.ndarray]:
    return [_trimf(universe, tuple(r * b for b in abc)) for abc in _UNIT_SETS]


def _centroid_rows(u: np.ndarray, mf: np.ndarray) -> np.ndarray:
    """Exact centroid of piecewise-linear memberships (one per row); 0 where the area is 0."""
    x1, x2 = u[:-1], u[1:]
    y1, y2 = mf[:, :-1], mf[:, 1:]
    dx = x2 - x1
    area = 0.5 * dx * (y1 + y2)
    # Moment of a trapezoid between x1 and x2 with heights y1, y2.
    moment = dx * (y1 * (2 * x1 + x2) + y2 * (x1 + 2 * x2)) / 6.0
    a = area.sum(axis=1)
    m = moment.sum(axis=1)
    out = np.zeros(len(mf))
    nz = a > 1e-15
    out[nz] = m[nz] / a[nz]
    return out


@functools.lru_cache(maxsize=8)
def _surface(params: FuzzyParams) -> np.ndarray:
    """
    Return the control surface of ``params``, from the user cache when it is there.

    Building it costs about 0.4 s (and importing scikit-fuzzy); the cache entry is keyed by
    the parameters, the package version and this module's source. An unwritable or
    damaged cache only means computing it again.
    """
    from fsmc_ros.core import cache
    key = 'fuzzy/surface-' + cache.digest([repr(params), Path(__file__).read_text('utf-8')])
    n = int(params.surface_points)
    table = cache.load_array(key)
    if table is not None and table.shape == (n, n) and table.dtype == np.float64:
        return table
    table = compute_surface(params)
    cache.store_array(key, table)
    return table


def compute_surface(params: FuzzyParams) -> np.ndarray:
    """Compute the control surface G on the (s2, s2_dot) grid by Mamdani inference."""
    n_u = int(params.universe_points)
    n_s = int(params.surface_points)
    u_in1 = np.linspace(-params.s2_range, params.s2_range, n_s)
    u_in2 = np.linspace(-params.s2_dot_range, params.s2_dot_range, n_s)
    mu1 = np.array(_memberships(u_in1, params.s2_range))      # (5, n_s): memberships of nodes
    mu2 = np.array(_memberships(u_in2, params.s2_dot_range))
    u_out = np.linspace(-params.g_range, params.g_range, n_u)
    mf_out = np.array(_memberships(u_out, params.g_range))    # (5, n_u)
    table = np.empty((n_s, n_s))
    for i in range(n_s):
        w = np.minimum(mu1[:, i][:, None], mu2)                # (5, n_s) firing strengths
        agg = np.max(np.minimum(w[:, :, None], mf_out[:, None, :]), axis=0)   # (n_s, n_u)
        table[i] = _centroid_rows(u_out, agg)
    # The sets and rules are odd-symmetric, so is G; symmetrising removes rounding residue
    # (G(0, 0) is exactly 0 instead of 1e-17).
    return 0.5 * (table - table[::-1, ::-1])


@jitable
def surface_lookup(rows: Any, grid: tuple[float, float, float, float, int], s2: float,
                   s2_dot: float) -> float:
    """
    Bilinear interpolation of the control surface ``rows`` at (s2, s2_dot) [m/s].

    ``rows[i, j]`` is G at node (i, j) (a :func:`~fsmc_ros.core.mathlib.table2d`, or the
    2-D table when compiled);
    ``grid`` is (r1, r2, h1, h2, n): the universes' half-widths and steps, nodes per axis.
    Inputs beyond the universes are clipped to their edges.
    """
    r1, r2, h1, h2, n = grid
    a = s2 if s2 < r1 else r1
    a = a if a > -r1 else -r1
    b = s2_dot if s2_dot < r2 else r2
    b = b if b > -r2 else -r2
    fi = (a + r1) / h1
    fj = (b + r2) / h2
    i = int(fi)
    j = int(fj)
    n2 = n - 2
    if i > n2:
        i = n2
    if j > n2:
        j = n2
    ti = fi - i
    tj = fj - j
    g0 = rows[i, j] + (rows[i, j + 1] - rows[i, j]) * tj
    g1 = rows[i + 1, j] + (rows[i + 1, j + 1] - rows[i + 1, j]) * tj
    return g0 + (g1 - g0) * ti


# FuzzyGain.rows by parameter set, the oldest dropped past _ROWS_MAX
_ROWS: dict[Any, dict[tuple[int, int], float]] = {}
_ROWS_MAX = 8


class FuzzyGain:
    """
    G(s2, s2_dot) of Sec. 3.3 through its precomputed control surface.

    ``g(s2, s2_dot)`` evaluates one point on floats; ``g_array`` evaluates numpy arrays.
    """

    def __init__(self, params: FuzzyParams = FuzzyParams()) -> None:
        self.params = params
        self.table = _surface(params)
        n = self.table.shape[0]
        self._n = n
        self._r1 = float(params.s2_range)
        self._r2 = float(params.s2_dot_range)
        self._h1 = 2.0 * self._r1 / (n - 1)
        self._h2 = 2.0 * self._r2 / (n - 1)
        self._rows: Any = None

    @property
    def rows(self) -> dict[tuple[int, int], float]:
        """
        Return the surface as a :func:`table2d` (fast to index in Python; built on demand).

        Built once a process per parameter set (0.3 s for the paper's 201 x 201 surface:
        every interpreted run of a study or of the physics plant would pay it) and only
        read after.
        """
        if self._rows is None:
            rows = _ROWS.get(self.params)
            if rows is None:
                rows = table2d(self.table.tolist())
                if len(_ROWS) >= _ROWS_MAX:
                    _ROWS.pop(next(iter(_ROWS)))
                _ROWS[self.params] = rows
            self._rows = rows
        return self._rows

    @property
    def lookup(self) -> tuple[float, float, float, float, int]:
        """Grid of the surface for :func:`surface_lookup`: (r1, r2, h1, h2, n)."""
        return (self._r1, self._r2, self._h1, self._h2, self._n)

    def g(self, s2: float, s2_dot: float) -> float:
        """Fuzzy output G [m/s] at one point (bilinear on the surface)."""
        return surface_lookup(self.rows, self.lookup, s2, s2_dot)

    def g_array(self, s2: Any, s2_dot: Any) -> np.ndarray:
        """Fuzzy output G [m/s] on arrays (same arithmetic as :meth:`g`)."""
        a = np.clip(np.asarray(s2, dtype=float), -self._r1, self._r1)
        b = np.clip(np.asarray(s2_dot, dtype=float), -self._r2, self._r2)
        fi = (a + self._r1) / self._h1
        fj = (b + self._r2) / self._h2
        i = np.minimum(fi.astype(np.int64), self._n - 2)
        j = np.minimum(fj.astype(np.int64), self._n - 2)
        ti = fi - i
        tj = fj - j
        tab = self.table
        g0 = tab[i, j] + (tab[i, j + 1] - tab[i, j]) * tj
        g1 = tab[i + 1, j] + (tab[i + 1, j + 1] - tab[i + 1, j]) * tj
        return g0 + (g1 - g0) * ti

    def skfuzzy_system(self) -> Any:
        """Build the scikit-fuzzy ``ControlSystem`` this surface is computed from."""
        from skfuzzy import control as ctrl
        p = self.params
        n_u = int(p.universe_points)
        s2 = ctrl.Antecedent(np.linspace(-p.s2_range, p.s2_range, n_u), 's2')
        s2_dot = ctrl.Antecedent(np.linspace(-p.s2_dot_range, p.s2_dot_range, n_u), 's2_dot')
        g = ctrl.Consequent(np.linspace(-p.g_range, p.g_range, n_u), 'G')
        for var, r in ((s2, p.s2_range), (s2_dot, p.s2_dot_range), (g, p.g_range)):
            for term, mf in zip(TERMS, _memberships(var.universe, r)):
                var[term] = mf
        rules = [ctrl.Rule(s2[t] & s2_dot[t], g[t]) for t in TERMS]
        return ctrl.ControlSystem(rules)

    def skfuzzy_simulation(self) -> Any:
        """Return a ``ControlSystemSimulation`` of :meth:`skfuzzy_system` (no cache)."""
        from skfuzzy import control as ctrl
        return ctrl.ControlSystemSimulation(self.skfuzzy_system(), cache=False)

    @staticmethod
    def skfuzzy_compute(sim: Any, s2: float, s2_dot: float) -> float:
        """Evaluate with scikit-fuzzy; G = 0 where no rule fires (empty output)."""
        sim.input['s2'] = s2
        sim.input['s2_dot'] = s2_dot
        sim.compute()
        return float(sim.output.get('G', 0.0))
