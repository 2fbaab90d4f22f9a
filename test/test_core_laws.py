"""The control laws and the plant against values derived by hand, and Lyapunov checks."""

import math

import numpy as np
from numpy.testing import assert_allclose
import pytest

from fsmc_ros.core.disturbance import Disturbance
from fsmc_ros.core.dynamic import DynamicController, torque_law
from fsmc_ros.core.kinematic import (KinematicController, angular_law, error_posture,
                                     linear_law, s2_derivative)
from fsmc_ros.core.limits import CommandLimiter
from fsmc_ros.core.mathlib import sig, wrap_angle, wrap_angle_scalar
from fsmc_ros.core.params import (ChannelParams, DisturbanceParams, DynamicParams,
                                  KinematicParams, LimitParams, PlantParams, RobotParams)
from fsmc_ros.core.plant import Plant, wheel_speeds

PAPER_K = KinematicParams()
PAPER_D = DynamicParams()
ROBOT = RobotParams()
NO_DIST = DisturbanceParams(**{ch: DisturbanceParams.channel(ch, shape='none')
                               for ch in DisturbanceParams.CHANNELS})


def test_error_posture_by_hand():
    # Robot at (1, 2) heading pi/2, reference at (2, 2) heading pi: the offset (1, 0) in the
    # world is straight to the robot's right, so x_e = 0, y_e = -1, theta_e = pi/2.
    x_e, y_e, th_e = error_posture(1.0, 2.0, math.pi / 2, 2.0, 2.0, math.pi)
    assert_allclose((x_e, y_e, th_e), (0.0, -1.0, math.pi / 2), atol=1e-15)


def test_wrap_angle_range():
    a = np.array([-3 * math.pi, -math.pi, 0.0, math.pi, 3 * math.pi, 7.0])
    w = wrap_angle(a)
    assert np.all(w > -math.pi) and np.all(w <= math.pi)
    assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    assert wrap_angle(-math.pi) == math.pi  # the interval is (-pi, pi]


def test_scalar_wrap_angle_equals_the_remainder_bit_for_bit():
    # The scalar path skips the remainder where it is exact: the same floats everywhere,
    # at the interval's ends, next to them, beyond one turn and for inf and nan.
    pi, two_pi = math.pi, 2.0 * math.pi
    special = [0.0, -0.0, pi, -pi, two_pi, -two_pi, 3 * pi, -3 * pi, 1e-300, -1e-300,
               math.inf, -math.inf, math.nan, 1e9, -1e9]
    near = [math.nextafter(a, d) for a in (pi, -pi, 0.0, pi - two_pi)
            for d in (math.inf, -math.inf)]
    rng = np.random.default_rng(3)
    drawn = list(rng.uniform(-4 * pi, 4 * pi, 2000)) + list(rng.uniform(-1e-3, 1e-3, 200))
    values = [float(a) for a in special + near + drawn]
    fast = np.array([wrap_angle_scalar(a) for a in values])
    full = np.array([wrap_angle(a) for a in values])
    assert np.array_equal(fast.view(np.int64), full.view(np.int64))
    # and the fast path was taken (for a quarter of the drawn angles and the small ones)
    assert sum(0.0 < pi - a < two_pi for a in values) > 600


def test_sig_is_sign_preserving():
    # sig(x)^a = |x|^a sign(x): real for negative x, odd, and 0 at 0.
    assert sig(-0.5, 0.9) == -(0.5 ** 0.9)
    assert sig(0.0, 0.9) == 0.0
    assert_allclose(sig(np.array([-2.0, 2.0]), 0.9, __import__(
        'fsmc_ros.core.mathlib', fromlist=['ARRAY']).ARRAY), [-(2 ** 0.9), 2 ** 0.9])


def test_angular_law_by_hand():
    # eq. (18): omega_c = omega_r + beta sig(theta_e)^(9/10) + alpha theta_e with
    # alpha = beta = 50; 0.5^0.9 = exp(0.9 ln 0.5) = exp(-0.6238325) = 0.5358867.
    # theta_e = 0.5:  2 + 50 * 0.5358867 + 25 = 53.794337
    # theta_e = -0.5: 2 - 26.794337 - 25 = -49.794337
    assert angular_law(0.5, 2.0, PAPER_K) == pytest.approx(53.794337, abs=1e-6)
    assert angular_law(-0.5, 2.0, PAPER_K) == pytest.approx(-49.794337, abs=1e-6)
    assert angular_law(0.0, 2.0, PAPER_K) == 2.0


def test_linear_law_by_hand():
    # eq. (36) with x_e = 0.3, y_e = 0.1, v_r = 2, omega_r = 2, G_hat = 1, k = 30,
    # delta = 0.08: s2 = 0.2; v_c = 2 + 0.6 + 0.2 + 30 * 0.2 + 0.2 / 0.28
    #             = 8.8 + 0.7142857 = 9.5142857
    assert linear_law(0.3, 0.1, 2.0, 2.0, 1.0, PAPER_K) == pytest.approx(9.5142857, abs=1e-7)


def test_s2_derivative_by_hand():
    # eq. (10): x_e' = y_e w + v_r cos(th_e) - v, y_e' = -x_e w + v_r sin(th_e).
    # x_e = 0.3, y_e = 0.1, th_e = 0, v = 1, w = 2, v_r = 2:
    # x_e' = 0.2 + 2 - 1 = 1.2; y_e' = -0.6; s2' = 1.8
    assert s2_derivative(0.3, 0.1, 0.0, 1.0, 2.0, 2.0) == pytest.approx(1.8, abs=1e-15)


def test_torque_law_by_hand():
    # eq. (50)/(52) with V_c' = (1, 0.5), s3 = 0.5, s4 = -0.2, eps = 80, mu = 30,
    # delta = 0.95: a_v = 1 + 80 * 0.5 / 1.45 + 15 = 43.586207
    #               a_w = 0.5 - 80 * 0.2 / 1.15 - 6 = -19.413043
    # Q_hat^-1 = beta^-1 M: tau_r = R/2 (m a_v + I a_w / L), tau_l = R/2 (m a_v - I a_w / L)
    #   m a_v = 174.344828, I a_w / L = -388.260870
    #   tau_r = 0.015 * (174.344828 - 388.260870) = -3.208741
    #   tau_l = 0.015 * (174.344828 + 388.260870) = 8.439085
    tau_r, tau_l = torque_law(1.0, 0.5, 0.5, -0.2, PAPER_D, ROBOT)
    assert tau_r == pytest.approx(-3.208741, abs=1e-6)
    assert tau_l == pytest.approx(8.439085, abs=1e-6)


def test_torque_law_inverts_the_nominal_model():
    # M^-1 beta tau must give back the demanded accelerations (eq. 47 with R = 0).
    rng = np.random.default_rng(3)
    for _ in range(20):
        vcd, wcd, s3, s4 = rng.normal(size=4)
        tau_r, tau_l = torque_law(vcd, wcd, s3, s4, PAPER_D, ROBOT)
        a_v = (tau_r + tau_l) / ROBOT.wheel_radius / ROBOT.mass
        a_w = ROBOT.half_track * (tau_r - tau_l) / ROBOT.wheel_radius / ROBOT.inertia
        assert a_v == pytest.approx(vcd + 80 * s3 / (abs(s3) + 0.95) + 30 * s3, rel=1e-12)
        assert a_w == pytest.approx(wcd + 80 * s4 / (abs(s4) + 0.95) + 30 * s4, rel=1e-12)


def test_the_paper_law_gives_eq18_and_the_eq15_surface_bit_for_bit():
    # kinematic_law takes the terminal power once for omega_c and s1: the same floats as
    # angular_law and as the surface written out
    from fsmc_ros.core.kinematic import kinematic_law, LAW_CODES
    from fsmc_ros.core.mathlib import sig
    rng = np.random.default_rng(3)
    for x_e, y_e, th_e, v, w, w_r in rng.uniform(-2.0, 2.0, (200, 6)):
        _, w_c, s1, s2, _ = kinematic_law(LAW_CODES['paper'], x_e, y_e, th_e, v, w, 1.0, w_r,
                                          0.0, 0.3, PAPER_K)
        assert w_c == angular_law(th_e, w_r, PAPER_K)
        assert s1 == ((w_r - w) + PAPER_K.alpha * th_e
                      + PAPER_K.beta * sig(th_e, PAPER_K.q / PAPER_K.p))
        assert s2 == x_e - y_e


def test_lyapunov_angular_eq22():
    # With omega = omega_c and no disturbance, theta_e' = omega_r - omega_c and
    # V' = theta_e theta_e' = -beta |theta_e|^(q/p + 1) - alpha theta_e^2 <= 0.
    rng = np.random.default_rng(0)
    for th_e, w_r in rng.uniform([-math.pi, -5], [math.pi, 5], (500, 2)):
        w_c = angular_law(th_e, w_r, PAPER_K)
        v_dot = th_e * (w_r - w_c)
        assert v_dot <= 0.0
        assert v_dot == pytest.approx(-50 * abs(th_e) ** 1.9 - 50 * th_e ** 2, rel=1e-9,
                                      abs=1e-12)


def test_lyapunov_linear_eq33():
    # On theta_e = 0 with v = v_c and dv = 0, eq. (28): s2' = w_r y_e + w_r x_e + v_r - v_c,
    # so V_l' = s2 s2' = -G_hat s2^2 / (|s2| + delta) - k s2^2 <= 0 for G_hat >= 0.
    rng = np.random.default_rng(1)
    for x_e, y_e, v_r, w_r, g_hat in rng.uniform([-3, -3, 0, -4, 0], [3, 3, 3, 4, 2],
                                                 (500, 5)):
        v_c = linear_law(x_e, y_e, v_r, w_r, g_hat, PAPER_K)
        s2 = x_e - y_e
        v_dot = s2 * (w_r * y_e + w_r * x_e + v_r - v_c)
        assert v_dot <= 1e-12


def test_lyapunov_dynamic_eq56():
    # Torques from the law applied to the nominal, undisturbed plant: S' = V_c' - V' and
    # V_d' = S.S' = -eps s^2/(|s|+delta) - mu s^2 summed over s3, s4, <= 0.
    plant = Plant(ROBOT, PlantParams(), Disturbance(NO_DIST))
    rng = np.random.default_rng(2)
    for _ in range(300):
        vcd, wcd, s3, s4 = rng.normal(scale=3.0, size=4)
        tau_r, tau_l = torque_law(vcd, wcd, s3, s4, PAPER_D, ROBOT)
        deriv = plant.derivative(0.0, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), tau_r, tau_l)
        s3_dot, s4_dot = vcd - deriv[3], wcd - deriv[4]
        v_dot = s3 * s3_dot + s4 * s4_dot
        expected = -(80 * s3 * s3 / (abs(s3) + 0.95) + 30 * s3 * s3
                     + 80 * s4 * s4 / (abs(s4) + 0.95) + 30 * s4 * s4)
        assert v_dot <= 0.0
        assert v_dot == pytest.approx(expected, rel=1e-9)


def test_plant_constant_torque_is_exact():
    # No disturbance, theta = 0, constant tau_r = tau_l = 0.03 N m: force = 2 N,
    # a = 2 / 4 = 0.5 m/s^2, so v(1 s) = 0.5 m/s and x(1 s) = 0.25 m; RK4 is exact here.
    plant = Plant(ROBOT, PlantParams(), Disturbance(NO_DIST))
    plant.reset(0.0, 0.0, 0.0)
    for k in range(100):
        plant.step(k * 0.01, 0.01, 0.03, 0.03)
    x, y, th, v, w, pr, pl = plant.state
    assert_allclose((x, y, th, v, w), (0.25, 0.0, 0.0, 0.5, 0.0), atol=1e-12)
    # Wheel angle = x / R_a for straight motion: 0.25 / 0.03.
    assert_allclose((pr, pl), (0.25 / 0.03, 0.25 / 0.03), rtol=1e-12)


def test_plant_pure_rotation():
    # tau_r = -tau_l = 0.01 N m: moment = L (tau_r - tau_l) / R_a = 0.15 * 0.02 / 0.03 = 0.1
    # N m, omega' = 0.1 / 3; after 2 s: omega = 1/15 rad/s, theta = 1/15 rad, x = y = 0.
    plant = Plant(ROBOT, PlantParams(), Disturbance(NO_DIST))
    plant.reset(1.0, 2.0, 0.0)
    for k in range(200):
        plant.step(k * 0.01, 0.01, 0.01, -0.01)
    x, y, th, v, w, _, _ = plant.state
    assert_allclose((x, y, th, v, w), (1.0, 2.0, 1 / 15, 0.0, 1 / 15), atol=1e-12)


def test_plant_kinematic_disturbance_moves_the_robot():
    # dv = 1 m/s step on 0 < t < 1 with no torque: x' = dv, so x(2 s) = 1 m (the window
    # edges are open; RK4 on a step is exact to one step of 1 ms).
    dist = DisturbanceParams(dv=DisturbanceParams.channel('dv', shape='step', amplitude=1.0,
                                                          start=0.0, end=1.0),
                             domega=NO_DIST.domega, r_v=NO_DIST.r_v, r_omega=NO_DIST.r_omega)
    plant = Plant(ROBOT, PlantParams(), Disturbance(dist))
    plant.reset(0.0, 0.0, 0.0)
    for k in range(2000):
        plant.step(k * 0.001, 0.001, 0.0, 0.0)
    assert plant.state[0] == pytest.approx(1.0, abs=1e-3)
    assert plant.state[3] == 0.0  # the body velocity itself is not disturbed


def test_paper_disturbance_eq58_59():
    d = Disturbance(DisturbanceParams())
    t = 4.5
    s = math.sin(t - math.pi)
    assert_allclose(d(t), (s, 2 * s, 2.5 * s, 1.5 * s), rtol=1e-15)
    assert d(3.9) == (0.0, 0.0, 0.0, 0.0) and d(5.0) == (0.0, 0.0, 0.0, 0.0)


def test_noise_disturbance_is_seeded_and_has_the_rms():
    ch = ChannelParams(shape='noise', amplitude=0.5, start=0.0, end=math.inf, seed=7)
    from fsmc_ros.core.disturbance import Channel
    t = np.linspace(0.001, 200.0, 200000)
    a, b = Channel(ch)(t), Channel(ch)(t)
    assert np.array_equal(a, b)
    assert np.sqrt(np.mean(a * a)) == pytest.approx(0.5, rel=0.1)


def test_wheel_speeds_eq1_eq2():
    # v = 1 m/s, omega = 2 rad/s: right = (1 + 0.3) / 0.03, left = (1 - 0.3) / 0.03.
    wr, wl = wheel_speeds(1.0, 2.0, ROBOT)
    assert (wr, wl) == pytest.approx((1.3 / 0.03, 0.7 / 0.03))
    # And back through eq. (1)-(2).
    assert 0.03 * (wr + wl) / 2 == pytest.approx(1.0)
    assert 0.03 / (2 * 0.15) * (wr - wl) == pytest.approx(2.0)


def test_limiter_keeps_curvature():
    lim = CommandLimiter(LimitParams(v_max=1.0, omega_max=10.0), ROBOT)
    v, w, sat = lim.apply(2.0, 1.0, 0.01)
    assert sat and v == pytest.approx(1.0) and w == pytest.approx(0.5)  # w / v kept at 0.5
    lim = CommandLimiter(LimitParams(wheel_speed_max=10.0), ROBOT)
    v, w, sat = lim.apply(1.0, 2.0, 0.01)
    # Fastest wheel (1 + 0.3) / 0.03 = 43.3 rad/s scaled to 10: factor 0.3 / 1.3.
    assert sat and v == pytest.approx(0.3 / 1.3) and w == pytest.approx(0.6 / 1.3)
    assert max(abs(x) for x in wheel_speeds(v, w, ROBOT)) == pytest.approx(10.0)


def test_limiter_acceleration():
    lim = CommandLimiter(LimitParams(accel_v_max=1.0, accel_omega_max=2.0), ROBOT)
    v, w, sat = lim.apply(5.0, -5.0, 0.1)
    assert sat and v == pytest.approx(0.1) and w == pytest.approx(-0.2)
    v, w, _ = lim.apply(5.0, -5.0, 0.1)
    assert v == pytest.approx(0.2) and w == pytest.approx(-0.4)


def test_limiter_infinite_limits_pass_through_exactly():
    lim = CommandLimiter(LimitParams(), ROBOT)
    assert lim.apply(1.2345678901234567, -9.87654321, 0.001) == (
        1.2345678901234567, -9.87654321, False)


def test_g_hat_integrates_magnitude_and_is_clamped():
    kin = KinematicController(KinematicParams(g_hat_max=0.5))
    g_hats = []
    for k in range(400):
        out = kin.step(k * 0.001, 0.001, 0.0, 0.0, 0.0, 0.0, 0.0, 0.8, 0.0, 0.0, 1.0, 0.0)
        g_hats.append(out.g_hat)
    assert g_hats[0] == 0.0
    assert all(b >= a for a, b in zip(g_hats, g_hats[1:]))  # non-decreasing, non-negative
    assert max(g_hats) == 0.5


def test_dynamic_derivative_filter_starts_at_zero():
    dyn = DynamicController(PAPER_D, ROBOT)
    first = dyn.step(0.0, 0.001, 50.0, -20.0, 0.0, 0.0)
    assert first.v_c_dot == 0.0 and first.omega_c_dot == 0.0
    # A ramp of V_c at 1 m/s^2 is followed by the filtered derivative.
    for k in range(1, 200):
        out = dyn.step(k * 0.001, 0.001, 50.0 + k * 0.001, -20.0, 0.0, 0.0)
    assert out.v_c_dot == pytest.approx(1.0, rel=1e-6)
    assert out.omega_c_dot == pytest.approx(0.0, abs=1e-12)


def test_torque_limit_scales_both_wheels():
    dyn = DynamicController(DynamicParams(tau_max=1.0), ROBOT)
    out = dyn.step(0.0, 0.001, 10.0, 1.0, 0.0, 0.0)
    free = torque_law(0.0, 0.0, 10.0, 1.0, PAPER_D, ROBOT)
    assert out.saturated
    assert max(abs(out.tau_r), abs(out.tau_l)) == pytest.approx(1.0)
    assert out.tau_r / out.tau_l == pytest.approx(free[0] / free[1])
