"""The offline closed loop: convergence, determinism, result content."""

import math

import numpy as np
import pytest

from fsmc_ros.core.config import load_config
from fsmc_ros.core.metrics import compute_metrics, settle_time
from fsmc_ros.core.simulation import SIGNALS, simulate
from fsmc_ros.core.trajectory import PATHS, Trajectory


@pytest.fixture(scope='module')
def circle():
    # The paper's circle with its consistent heading (the literal theta_r = 2t is not the
    # circle's tangent; see DESIGN.md §3 and test_paper_reference_circle_is_not_trackable).
    return simulate(load_config(None, {'scenario.reference': 'consistent'}))


def test_paper_circle_converges_and_rejects_the_disturbance(circle):
    pos = np.hypot(circle.x_e, circle.y_e)
    t = circle.t
    window = (t >= 3.0) & (t < 4.0)
    assert np.all(pos[window] < 0.05)              # under 5 cm within 3 s
    assert np.all(pos[t >= 6.0] < 0.05)            # and again after the disturbance (4-5 s)
    tau = np.concatenate([circle.tau_r, circle.tau_l])
    assert np.all(np.isfinite(tau)) and np.max(np.abs(tau[t.repeat(1)[:0].size:])) < 1e3
    m = circle.metrics()
    assert m['convergence_time_before_s'] is not None and m['convergence_time_before_s'] < 3.0
    assert m['convergence_time_after_s'] is not None


def test_every_signal_is_recorded(circle):
    n = len(circle.t)
    assert n == 10001 and circle.t[-1] == pytest.approx(10.0)
    for name in SIGNALS:
        assert len(circle[name]) == n and np.all(np.isfinite(circle[name])), name
    # The disturbance is recorded where it acts, and only there.
    on = (circle.t > 4.0) & (circle.t < 5.0)
    assert np.all(circle.dv[~on] == 0.0) and np.abs(circle.dv[on]).max() > 0.9


def test_two_runs_are_identical_bit_for_bit(circle):
    again = simulate(load_config(None, {'scenario.reference': 'consistent'}))
    for name in SIGNALS:
        assert np.array_equal(circle[name], again[name]), name


def test_initial_pose_is_reference_minus_offsets(circle):
    ref = Trajectory('circle', 'consistent').evaluate(0.0)
    assert circle.x[0] == pytest.approx(ref.x_r - 2.0)
    assert circle.y[0] == pytest.approx(ref.y_r - 1.0)
    assert circle.theta[0] == pytest.approx(ref.theta_r - math.pi / 6)


def test_paper_reference_circle_is_not_trackable():
    # theta_r = 2t is 90 degrees off the circle's tangent: the law aligns the heading with
    # theta_r and cannot then also hold the position (DESIGN.md §3).
    r = simulate(load_config(None, {'scenario.duration': 4.0}))
    assert np.hypot(r.x_e, r.y_e)[-1000:].min() > 0.5
    assert np.abs(r.theta_e[-1000:]).max() < 0.01


def test_limitation_no_convergence_for_right_turns():
    # Known limitation (DESIGN.md §3): once theta_e = 0 and s2 = 0, y_e' = -omega_r y_e,
    # which grows for omega_r < 0. A clockwise circle does not converge; the same circle
    # counter-clockwise does.
    common = {'scenario.reference': 'consistent', 'scenario.duration': 6.0}
    left = simulate(load_config(None, dict(common)))
    right = simulate(load_config(None, dict(common, **{'scenario.omega_r': -2.0})))
    assert np.hypot(left.x_e, left.y_e)[-1] < 0.05
    assert np.hypot(right.x_e, right.y_e)[-1] > 0.5


@pytest.mark.parametrize('name', PATHS)
def test_consistent_references_are_the_path_derivatives(name):
    traj = Trajectory(name, 'consistent')
    t = np.linspace(0.1, 9.9, 2000)
    ref = traj.evaluate(t)
    dt = 1e-6
    plus, minus = traj.evaluate(t + dt), traj.evaluate(t - dt)
    speed = np.hypot(plus.x_r - minus.x_r, plus.y_r - minus.y_r) / (2 * dt)
    np.testing.assert_allclose(ref.v_r, speed, rtol=1e-6, atol=1e-6)
    heading_rate = np.unwrap(np.array([minus.theta_r, plus.theta_r]), axis=0)
    np.testing.assert_allclose(ref.omega_r, (heading_rate[1] - heading_rate[0]) / (2 * dt),
                               rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ref.v_r_dot, (plus.v_r - minus.v_r) / (2 * dt), atol=1e-4)
    np.testing.assert_allclose(ref.omega_r_dot, (plus.omega_r - minus.omega_r) / (2 * dt),
                               atol=1e-3)
    # Scalar and array evaluation agree.
    one = traj.evaluate(float(t[7]))
    assert one.x_r == pytest.approx(ref.x_r[7]) and one.omega_r == pytest.approx(ref.omega_r[7])


def test_paper_references_are_literal():
    ref = Trajectory('sine', 'paper').evaluate(np.array([0.0, 1.0]))
    np.testing.assert_allclose(ref.theta_r, [0.0, 2.0])
    np.testing.assert_allclose(ref.v_r, [2.0, 2.0])
    np.testing.assert_allclose(ref.y_r, [0.0, math.sin(2.0)])


def test_settle_time_definition():
    t = np.arange(10.0)
    ok = np.array([0, 0, 1, 0, 1, 1, 1, 1, 1, 1], bool)
    assert settle_time(t, ok) == 4.0
    assert settle_time(t, np.ones(10, bool)) == 0.0
    assert settle_time(t, np.zeros(10, bool)) is None


def test_metrics_by_hand():
    # Errors of 0.1 m on x until t = 2 s then 0: mean |x_e| = 0.1 * 2 / 5 (5 samples).
    series = {'t': np.array([0.0, 1.0, 2.0, 3.0, 4.0]),
              'x_e': np.array([0.1, -0.1, 0.0, 0.0, 0.0]),
              'y_e': np.zeros(5), 'theta_e': np.array([0.0, 0.0, 0.0, 0.1, 0.0]),
              'tau_r': np.array([1.0, -2.0, 0.0, 0.0, 0.0]), 'tau_l': np.zeros(5)}
    m = compute_metrics(series, (3.5, 4.5), threshold=0.05)
    assert m['mean_abs_xe'] == pytest.approx(0.04)
    assert m['convergence_time_before_s'] == 2.0
    assert m['convergence_time_after_s'] == 4.0
    assert m['convergence_time_before_theta_s'] is None  # theta_e = 0.1 at t = 3 < 3.5
    assert m['max_abs_tau'] == 2.0
    # Trapezoid of tau^2: (1 + 4)/2 + (4 + 0)/2 = 4.5 N^2 m^2 s.
    assert m['control_effort'] == pytest.approx(4.5)
    assert m['rms_position_error'] == pytest.approx(math.sqrt(0.02 / 5))
