"""The fuzzy control surface against scikit-fuzzy's ControlSystemSimulation."""

import numpy as np
import pytest

from fsmc_ros.core.fuzzy import FuzzyGain, _memberships
from fsmc_ros.core.params import FuzzyParams


@pytest.fixture(scope='module')
def fuzzy():
    return FuzzyGain(FuzzyParams())


def _skfuzzy_grid(fz, s2, s2_dot):
    """Scikit-fuzzy outputs on points; G = 0 where no rule fires (checked separately)."""
    p = fz.params
    m1 = np.array(_memberships(s2, p.s2_range))
    m2 = np.array(_memberships(s2_dot, p.s2_dot_range))
    fires = np.minimum(m1, m2).max(axis=0) > 0
    out = np.zeros(len(s2))
    sim = fz.skfuzzy_simulation()
    sim.input['s2'] = s2[fires]
    sim.input['s2_dot'] = s2_dot[fires]
    sim.compute()
    out[fires] = sim.output['G']
    return out, fires


def test_surface_matches_skfuzzy_on_41x41_grid(fuzzy):
    p = fuzzy.params
    a, b = np.meshgrid(np.linspace(-p.s2_range, p.s2_range, 41),
                       np.linspace(-p.s2_dot_range, p.s2_dot_range, 41), indexing='ij')
    s2, s2_dot = a.ravel(), b.ravel()
    ref, fires = _skfuzzy_grid(fuzzy, s2, s2_dot)
    assert (~fires).sum() > 100 and (s2 * s2_dot < 0).sum() > 100  # mixed signs included
    ours = np.array([fuzzy.g(x, y) for x, y in zip(s2, s2_dot)])
    err = np.abs(ours - ref).max()
    assert err <= 0.01 * 2 * p.g_range, f'largest difference {err}'


def test_no_rule_fired_is_zero_and_skfuzzy_agrees(fuzzy):
    sim = fuzzy.skfuzzy_simulation()
    for s2, s2_dot in ((1.0, -4.0), (-0.9, 3.0), (0.7, -0.5)):
        sim.input['s2'] = s2
        sim.input['s2_dot'] = s2_dot
        sim.compute()
        assert 'G' not in sim.output  # scikit-fuzzy leaves the output undefined
        assert fuzzy.g(s2, s2_dot) == 0.0


def test_off_grid_points_where_rules_fire_clearly(fuzzy):
    # Between nodes the surface is bilinear. Where the firing strength is near zero the
    # Mamdani output jumps (documented); away from that, within 1 % of the output range.
    p = fuzzy.params
    rng = np.random.default_rng(5)
    pts = rng.uniform([-p.s2_range, -p.s2_dot_range], [p.s2_range, p.s2_dot_range], (4000, 2))
    n = int(p.surface_points)
    h1, h2 = 2 * p.s2_range / (n - 1), 2 * p.s2_dot_range / (n - 1)
    i = np.floor((pts[:, 0] + p.s2_range) / h1)
    j = np.floor((pts[:, 1] + p.s2_dot_range) / h2)
    clear = np.ones(len(pts), bool)
    for di in (0, 1):
        for dj in (0, 1):
            m1 = np.array(_memberships(-p.s2_range + (i + di) * h1, p.s2_range))
            m2 = np.array(_memberships(-p.s2_dot_range + (j + dj) * h2, p.s2_dot_range))
            clear &= np.minimum(m1, m2).max(axis=0) >= 0.05
    pts = pts[clear]
    assert len(pts) > 1000
    ref, _ = _skfuzzy_grid(fuzzy, pts[:, 0], pts[:, 1])
    err = np.abs(fuzzy.g_array(pts[:, 0], pts[:, 1]) - ref).max()
    assert err <= 0.01 * 2 * p.g_range, f'largest difference {err}'


def test_surface_shape(fuzzy):
    p = fuzzy.params
    assert fuzzy.g(0.0, 0.0) == 0.0
    # Both inputs PL at the universe edge: the PL set (r/2, r, r) unclipped, whose centroid
    # is r/2 + (2/3)(r/2) = 5r/6.
    assert fuzzy.g(p.s2_range, p.s2_dot_range) == pytest.approx(5 / 6 * p.g_range, abs=1e-3)
    # Inputs beyond the universe are clipped to its edge.
    assert fuzzy.g(10.0, 100.0) == fuzzy.g(p.s2_range, p.s2_dot_range)
    # Odd symmetry of the rule base.
    rng = np.random.default_rng(0)
    for a, b in rng.uniform(-1, 1, (200, 2)):
        assert fuzzy.g(-a, -4 * b) == pytest.approx(-fuzzy.g(a, 4 * b), abs=1e-12)


def test_scalar_and_array_evaluations_agree(fuzzy):
    rng = np.random.default_rng(9)
    pts = rng.uniform([-1.5, -5], [1.5, 5], (500, 2))
    assert np.array_equal(fuzzy.g_array(pts[:, 0], pts[:, 1]),
                          np.array([fuzzy.g(a, b) for a, b in pts]))
