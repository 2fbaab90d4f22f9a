"""The coupled law and the baselines: values derived by hand and closed-loop behaviour."""

import math

import numpy as np
from numpy.testing import assert_allclose
import pytest

from fsmc_ros.core.config import load_config
from fsmc_ros.core.kinematic import KinematicController
from fsmc_ros.core.laws import (coupled_angular, coupled_law, coupled_surfaces, kanayama_law,
                                sign, smc_sign_law)
from fsmc_ros.core.mathlib import ARRAY, sig
from fsmc_ros.core.params import KinematicParams
from fsmc_ros.core.simulation import simulate

P = KinematicParams()  # k = 30, alpha = beta = 50, q/p = 0.9, delta = 0.08, k_phi = 4


def test_kanayama_by_hand():
    # x_e = 0.2, y_e = 0.1, theta_e = 0.3, v_r = 2, omega_r = 1, K_x = 10, K_y = 25,
    # K_theta = 10: cos 0.3 = 0.9553365, sin 0.3 = 0.2955202
    # v = 2 * 0.9553365 + 10 * 0.2 = 3.9106730
    # omega = 1 + 2 * (25 * 0.1 + 10 * 0.2955202) = 1 + 2 * 5.4552020 = 11.9104041
    v_c, omega_c = kanayama_law(0.2, 0.1, 0.3, 2.0, 1.0, P)
    assert v_c == pytest.approx(3.9106730, abs=1e-7)
    assert omega_c == pytest.approx(11.9104041, abs=1e-7)


def test_kanayama_defaults_are_critically_damped():
    # Linearised at zero error on a straight reference (omega_r = 0, v_r constant):
    # y_e' = v_r theta_e, theta_e' = -v_r (K_y y_e + K_theta theta_e), so
    # y_e'' + v_r K_theta y_e' + v_r^2 K_y y_e = 0: a double root iff K_y = K_theta^2 / 4.
    assert P.k_y == pytest.approx(P.k_theta ** 2 / 4.0)


def test_smc_sign_by_hand():
    # y_e = 0 makes phi = 0, d phi/d y_e = k_phi v_r = 8, d phi/d v_r = 0.
    # x_e = 0.1, theta_e = 0.2, v = 1, omega = 0.5, v_r = 2, omega_r = 1, v_r' = 0:
    # v_c = omega y_e + v_r cos 0.2 + k x_e + P_v sign(x_e) = 1.9601332 + 3 + 1.5 = 6.4601332
    # s_theta = 0.2, reach = alpha s + P_w sign(s) = 10 + 2.5 = 12.5
    # omega_c = (omega_r + 8 * 2 * sin 0.2 + reach) / (1 + 8 * 0.1)
    #         = (1 + 3.1787093 + 12.5) / 1.8 = 9.2659496
    v_c, omega_c, _, s2, _ = smc_sign_law(0.1, 0.0, 0.2, 1.0, 0.5, 2.0, 1.0, 0.0, P)
    assert v_c == pytest.approx(6.4601332, abs=1e-7)
    assert omega_c == pytest.approx(9.2659496, abs=1e-7)
    assert s2 == 0.1
    assert sign(0.0) == 0.0 and sign(-3.0) == -1.0 and sign(2.0) == 1.0


def test_coupled_by_hand():
    # The inputs of test_smc_sign_by_hand with G_hat = 1:
    # v_c = 1.9601332 + 30 * 0.1 + 1 * 0.1 / (0.1 + 0.08) = 4.9601332 + 0.5555556 = 5.5156887
    # reach = 50 * 0.2 + 50 * 0.2^0.9 = 10 + 50 * 0.2349238 = 21.7461894
    # omega_c = (1 + 3.1787093 + 21.7461894) / 1.8 = 14.4027215
    v_c, omega_c, _, _, _ = coupled_law(0.1, 0.0, 0.2, 1.0, 0.5, 2.0, 1.0, 0.0, 1.0, P)
    assert v_c == pytest.approx(5.5156887, abs=1e-7)
    assert omega_c == pytest.approx(14.4027215, abs=1e-7)


def test_coupled_angular_law_gives_the_gftsm_reaching_law():
    # With omega = omega_c the model derivative of s_theta is exactly
    # -alpha s_theta - beta sig(s_theta)^(q/p), for either turning direction, wherever the
    # divisor 1 + x_e d phi/d y_e is above den_min (not clamped).
    rng = np.random.default_rng(3)
    n = 200
    x_e, y_e = rng.uniform(-0.5, 0.5, n), rng.uniform(-2, 2, n)
    th_e, v_r = rng.uniform(-1, 1, n), rng.uniform(0.2, 3, n)
    w_r, v_r_dot = rng.uniform(-3, 3, n), rng.uniform(-1, 1, n)
    s = coupled_surfaces(x_e, y_e, th_e, 0.0, 0.0, v_r, w_r, v_r_dot, P, ARRAY)
    s_th, phi_y, phi_v = s[2], s[4], s[5]
    ok = 1.0 + phi_y * x_e > P.den_min
    assert ok.sum() > n // 2
    reach = P.alpha * s_th + P.beta * sig(s_th, P.q / P.p, ARRAY)
    w_c = coupled_angular(x_e, y_e, th_e, s_th, reach, v_r, w_r, v_r_dot, phi_y, phi_v, P,
                          ARRAY)
    s_dot = coupled_surfaces(x_e, y_e, th_e, 0.0, w_c, v_r, w_r, v_r_dot, P, ARRAY)[3]
    assert_allclose(s_dot[ok], -reach[ok], rtol=1e-12, atol=1e-11)


def test_on_the_surfaces_the_lateral_error_decays_for_any_turn():
    # x_e = 0 and theta_e = -arctan(k_phi v_r y_e) give y_e' = -v_r sin(arctan(k_phi v_r y_e)),
    # whatever omega_r is: y_e y_e' < 0.
    y_e = np.linspace(-2, 2, 41)
    th_e = -np.arctan(P.k_phi * 2.0 * y_e)
    for omega in (-3.0, 0.0, 3.0):
        y_dot = -omega * 0.0 + 2.0 * np.sin(th_e)
        assert np.all(y_e[y_e != 0] * y_dot[y_e != 0] < 0)


def _circle_run(law: str, duration: float = 3.0):
    cfg = load_config(None, {'scenario.trajectory': 'circle', 'scenario.reference': 'consistent',
                             'scenario.omega_r': -2.0, 'scenario.duration': duration,
                             'kinematic.law': law})
    r = simulate(cfg)
    return r, np.hypot(r['x_e'], r['y_e'])


def test_coupled_converges_on_a_right_turn_where_the_paper_law_cannot():
    # Clockwise circle, omega_r = -2 rad/s. Paper law: once theta_e = 0 and s2 = 0,
    # y_e' = -omega_r y_e = 2 y_e (DESIGN.md §3), so the error grows like exp(2 t).
    paper, pos_p = _circle_run('paper')
    t = paper['t']
    i1, i2 = np.searchsorted(t, 1.5), np.searchsorted(t, 3.0)
    rate = math.log(pos_p[i2] / pos_p[i1]) / (t[i2] - t[i1])
    assert rate == pytest.approx(2.0, rel=0.1)
    assert paper.metrics()['convergence_time_before_s'] is None
    coupled, pos_c = _circle_run('coupled')
    m = coupled.metrics()
    assert m['convergence_time_before_s'] is not None and m['convergence_time_before_s'] < 2.5
    assert pos_c[-1] < 1e-4
    assert np.all(np.abs(coupled['omega_r']) > 1.99) and np.all(coupled['omega_r'] < 0)


@pytest.mark.parametrize('law', ['coupled', 'kanayama', 'smc_sign'])
def test_new_laws_remove_a_lateral_error_on_a_straight_line(law):
    cfg = load_config(None, {'scenario.trajectory': 'line', 'scenario.duration': 2.0,
                             'kinematic.law': law})
    r = simulate(cfg)
    assert abs(r['y_e'][-1]) < 0.01 and abs(r['x_e'][-1]) < 0.01


def test_controller_dispatches_on_the_law_and_keeps_the_positional_signature():
    args = (0.0, 0.001, 0.0, 0.0, 0.1, 0.0, 0.0, 0.1, 0.0, 0.0, 2.0, 1.0)
    outs = {}
    for law in ('paper', 'coupled', 'kanayama', 'smc_sign'):
        outs[law] = KinematicController(KinematicParams(law=law)).step(*args)
    assert outs['kanayama'].v_c == pytest.approx(kanayama_law(0.1 * math.cos(0.1),
                                                              -0.1 * math.sin(0.1), -0.1,
                                                              2.0, 1.0, P)[0])
    assert len({round(o.omega_c, 9) for o in outs.values()}) == 4
    # An explicit v_r_dot reaches the coupled law (d phi/d v_r = k_phi y_e / D).
    kc = KinematicController(KinematicParams(law='coupled'))
    a = kc.step(*args, v_r_dot=0.0).omega_c
    kc.reset()
    b = kc.step(*args, v_r_dot=1.0).omega_c
    assert a != b
