"""The velocity base's richer structures: second-order axes, turn stick-slip, world drift."""

import math

import numpy as np
import pytest

from fsmc_ros.core.base import (base_coefficients, COEFFICIENTS, exp2,
                                second_order_coefficients, VelocityBase)
from fsmc_ros.core.config import load_config
from fsmc_ros.core.params import BaseParams, ConfigError, PlantParams, RobotParams
from fsmc_ros.core.simulation import simulate, simulate_interpreted

ROBOT = RobotParams(wheel_radius=0.05, half_track=0.15)
DT = 0.02


def _base(substeps: int = 1, **kw: object) -> VelocityBase:
    base = VelocityBase(ROBOT, BaseParams(odometry='truth', **kw),
                        PlantParams(substeps=substeps), None, DT)
    base.reset(0.0, 0.0, 0.0)
    return base


def _step_response(t: float, wn: float, zeta: float) -> float:
    """Unit step response of w_n^2 / (s^2 + 2 zeta w_n s + w_n^2), zeta < 1."""
    wd = wn * math.sqrt(1.0 - zeta ** 2)
    return 1.0 - math.exp(-zeta * wn * t) * (math.cos(wd * t)
                                             + zeta / math.sqrt(1.0 - zeta ** 2)
                                             * math.sin(wd * t))


@pytest.mark.parametrize('zeta', [0.05, 0.3, 1.0, 1.0 + 1e-9, 2.5])
def test_exp2_is_the_matrix_exponential(zeta: float) -> None:
    # under-, critically and over-damped companion matrices against scipy's expm
    from scipy.linalg import expm
    a = np.array([[0.0, 1.0], [-100.0, -20.0 * zeta]])
    for t in (1e-4, 0.005, 0.3):
        assert exp2(a, t) == pytest.approx(expm(a * t), rel=1e-12, abs=1e-14)


def test_second_order_axes_are_exact_step_responses() -> None:
    # v: w_n 12 rad/s, zeta 0.3 (a 37 % overshoot); omega: 8 rad/s, 0.5; at every step
    # the true body velocities are the analytic step responses, whatever the step.
    for substeps in (1, 5):
        b = _base(substeps, v_natural_frequency=12.0, v_damping=0.3,
                  omega_natural_frequency=8.0, omega_damping=0.5)
        peak = 0.0
        for k in range(1, 51):
            b.step((k - 1) * DT, DT, 0.4, 0.6)
            _, _, _, v, w = b.odometry(DT)
            t = k * DT
            assert v == pytest.approx(0.4 * _step_response(t, 12.0, 0.3), abs=1e-12)
            assert w == pytest.approx(0.6 * _step_response(t, 8.0, 0.5), abs=1e-12)
            peak = max(peak, v)
        assert peak / 0.4 - 1.0 == pytest.approx(math.exp(-0.3 * math.pi / math.sqrt(0.91)),
                                                 abs=0.02)


def test_one_second_order_axis_keeps_the_lag_on_the_other() -> None:
    # omega second order, v with the first-order lag T = 0.1 s: v = 0.4 (1 - e^(-t/T)).
    b = _base(wheel_time_constant=0.1, omega_natural_frequency=8.0, omega_damping=0.5)
    plain = _base(wheel_time_constant=0.1)
    for k in range(1, 26):
        b.step((k - 1) * DT, DT, 0.4, 0.0)
        plain.step((k - 1) * DT, DT, 0.4, 0.0)
        v = b.odometry(DT)[3]
        assert v == pytest.approx(0.4 * (1.0 - math.exp(-k * DT / 0.1)), rel=1e-12)
        assert b.state == pytest.approx(plain.state, rel=1e-12, abs=1e-15)


def test_second_order_coefficients_integrate_the_wheel_angle() -> None:
    # The angle gain is the integral of the error: compare with the trapezoid of a fine grid.
    c = second_order_coefficients(20.0, 0.2, 0.01)
    s = np.linspace(0.0, 0.01, 20001)
    e = [exp2(np.array([[0.0, 1.0], [-400.0, -8.0]]), x)[0] for x in s]
    ints = np.trapezoid(np.array(e), s, axis=0)
    assert c[7:] == pytest.approx(tuple(ints), rel=1e-8)


def test_breakaway_sticks_then_slips_with_hysteresis() -> None:
    # No lag, s_b = 0.2, s_k = 0.1 rad/s: a ramp of the turn command up then down. Stuck
    # until the command passes 0.2 (then omega = u - 0.1, a jump to 0.1), slipping down
    # to u = 0.1 where it sticks again; the same the other way.
    b = _base(omega_breakaway=0.2, omega_kinetic=0.1)
    ramp = np.concatenate([np.linspace(0.0, 0.4, 41), np.linspace(0.4, -0.4, 81),
                           np.linspace(-0.4, 0.0, 41)])
    out = []
    for k, u in enumerate(ramp):
        b.step(k * DT, DT, 0.0, float(u))
        out.append(b.odometry(DT)[4])
    w = np.array(out)
    up = ramp[:41]
    assert np.all(w[:41][up <= 0.2 + 1e-12] == 0.0)
    assert w[:41][up > 0.2 + 1e-12] == pytest.approx(up[up > 0.2 + 1e-12] - 0.1, abs=1e-12)
    down = ramp[41:122]
    wd = w[41:122]
    sliding = down > 0.1 + 1e-12
    assert wd[sliding] == pytest.approx(down[sliding] - 0.1, abs=1e-12)
    stuck = (down <= 0.1 + 1e-12) & (down >= -0.2 - 1e-12)
    assert np.abs(wd[stuck]).max() < 1e-12 and wd[stuck].size > 10
    assert wd[down < -0.2 - 1e-12] == pytest.approx(down[down < -0.2 - 1e-12] + 0.1,
                                                    abs=1e-12)


@pytest.mark.parametrize('substeps', [1, 4])
def test_the_slip_time_lowers_the_resistance_from_breakaway_to_kinetic(substeps: int) -> None:
    # No lag, s_b = 0.2, s_k = 0.05 rad/s, tau_s = 0.1 s: a constant turn command of 0.3 from
    # rest breaks loose on the first internal step, then on the j-th internal step of the slip
    # omega = 0.3 - (s_k + (s_b - s_k) e^(-j h / tau_s)), and omega rises to 0.3 - s_k;
    # tau_s = 0 is the jump of today's breakaway, s_k at once.
    h = DT / substeps
    b = _base(substeps, omega_breakaway=0.2, omega_kinetic=0.05, omega_slip_time=0.1)
    jump = _base(substeps, omega_breakaway=0.2, omega_kinetic=0.05)
    w, w0 = [], []
    for k in range(40):
        b.step(k * DT, DT, 0.0, 0.3)
        jump.step(k * DT, DT, 0.0, 0.3)
        w.append(b.odometry(DT)[4])
        w0.append(jump.odometry(DT)[4])
    j = substeps * np.arange(1, 41)   # the internal step of the slip that ends each step
    expected = 0.3 - (0.05 + 0.15 * np.exp(-j * h / 0.1))
    assert np.array(w) == pytest.approx(expected, abs=1e-12)
    assert np.array(w0) == pytest.approx(np.full(40, 0.25), abs=1e-12)
    # it sticks again where the command falls to the resistance of the moment
    for k in range(40, 80):
        b.step(k * DT, DT, 0.0, 0.1)
    slipping = 0.1 - (0.05 + 0.15 * math.exp(-80 * substeps * h / 0.1))
    assert b.odometry(DT)[4] == pytest.approx(slipping, abs=1e-12)
    b.step(80 * DT, DT, 0.0, 0.04)
    assert b.odometry(DT)[4] == 0.0
    b.step(81 * DT, DT, 0.0, 0.15)   # stuck: below the breakaway level again
    assert b.odometry(DT)[4] == 0.0


def test_world_drift_turns_in_the_body_frame() -> None:
    # drift (0.05, 0) m/s in the odom frame, the base turning at 0.5 rad/s in place: the
    # pose moves 0.05 t along x, the forward velocity is 0.05 cos(theta).
    b = _base(drift_x=0.05)
    for k in range(1, 101):
        b.step((k - 1) * DT, DT, 0.0, 0.5)
        x, y, th, v, w = b.odometry(DT)
        assert x == pytest.approx(0.05 * k * DT, abs=1e-12)
        assert y == pytest.approx(0.0, abs=1e-12)
        assert v == pytest.approx(0.05 * math.cos(th), abs=1e-12)
    assert th == pytest.approx(1.0, abs=1e-12)


def test_neutral_structures_keep_the_plain_coefficients() -> None:
    plant = PlantParams(substeps=4)
    plain = dict(zip(COEFFICIENTS, base_coefficients(BaseParams(wheel_time_constant=0.05),
                                                     plant, DT)))
    assert all(plain[n] == 0.0 for n in ('skid', 'truth', 'axes', 'stick', 'drift',
                                         'v_lag_per_turn'))
    assert plain['pose'] == 1.0   # the pose is integrated
    with pytest.raises(ValueError, match='omega_kinetic'):
        BaseParams(omega_breakaway=0.1, omega_kinetic=0.2)
    with pytest.raises(ConfigError, match='omega_kinetic'):
        load_config('real_base.yaml', {'base.omega_kinetic': 0.1})
    # a turn lag runs the step per axis, with v's natural frequency (0: first order)
    turning = dict(zip(COEFFICIENTS, base_coefficients(
        BaseParams(wheel_time_constant=0.05, v_lag_per_turn=0.1), plant, DT)))
    assert turning['axes'] == 1.0 and turning['v_lag_per_turn'] == 0.1
    assert turning['v_wn'] == 0.0


@pytest.mark.parametrize('turn_rate', [0.0, 0.8, -0.8])
def test_the_turn_lag_slows_the_first_order_v_lag_by_one_plus_k_times_the_turn(
        turn_rate: float) -> None:
    """
    v_lag_per_turn k: while the wheels are set to turn at omega_w, v's lag is T (1 + k |omega_w|).

    The turn is held (its own lag settled first), then a speed step: v(t) is the exact
    first-order response of that lag, whichever way the base turns; omega stays at the
    turn, as without the turn lag.
    """
    tc, k = 0.05, 2.0
    base = _base(substeps=4, wheel_time_constant=tc, v_lag_per_turn=k)
    t = 0.0
    for _ in range(100):   # 2 s of the turn alone: omega_w settles to 1e-17 of turn_rate
        base.step(t, DT, 0.0, turn_rate)
        t += DT
    base.odometry(DT)
    assert base.odometry(DT)[4] == pytest.approx(turn_rate, abs=1e-12)
    lag = tc * (1.0 + k * abs(turn_rate))
    for k in range(1, 40):
        base.step(t, DT, 0.3, turn_rate)
        t += DT
        v, omega = base.odometry(DT)[3:]
        assert v == pytest.approx(0.3 * (1.0 - math.exp(-k * DT / lag)), abs=1e-12), k
        assert omega == pytest.approx(turn_rate, abs=1e-12)


def test_the_turn_lag_lowers_the_second_order_v_frequency_by_one_plus_k_times_the_turn(
) -> None:
    """A second-order v axis turning at omega_w: the step response of w_n / (1 + k |omega_w|)."""
    wn, zeta, k, turn_rate = 12.0, 0.3, 0.5, 1.0
    base = _base(substeps=4, v_natural_frequency=wn, v_damping=zeta, v_lag_per_turn=k)
    t = 0.0
    for _ in range(150):   # 3 s of the turn alone (its first-order lag 0: at once)
        base.step(t, DT, 0.0, turn_rate)
        t += DT
    base.odometry(DT)
    slowed = wn / (1.0 + k * turn_rate)
    for i in range(1, 60):
        base.step(t, DT, 0.3, turn_rate)
        t += DT
        v = base.odometry(DT)[3]
        assert v == pytest.approx(0.3 * _step_response(i * DT, slowed, zeta), abs=1e-9), i


def test_compiled_run_equals_the_interpreted_with_every_structure() -> None:
    config = load_config('real_base.yaml', {
        'scenario.duration': 6.0, 'base.odometry': 'truth', 'kinematic.law': 'coupled',
        'base.v_natural_frequency': 15.0, 'base.v_damping': 0.3,
        'base.omega_natural_frequency': 10.0, 'base.omega_damping': 0.5,
        'base.omega_breakaway': 0.1, 'base.omega_kinetic': 0.05, 'base.drift_x': 0.02,
        'base.drift_y': -0.01})
    a, b = simulate(config, engine='compiled'), simulate_interpreted(config)
    for name, arr in a.data.items():
        assert np.array_equal(arr, b.data[name]), name
    # the turn lag (v first order, so without v's natural frequency)
    turning = config.with_values(base__v_natural_frequency=0.0, base__v_lag_per_turn=0.2)
    a, b = simulate(turning, engine='compiled'), simulate_interpreted(turning)
    for name, arr in a.data.items():
        assert np.array_equal(arr, b.data[name]), name
    assert not np.array_equal(a.data['v'], simulate(
        turning.with_values(base__v_lag_per_turn=0.0), engine='compiled').data['v'])
    # the slip time of the breakaway
    slipping = config.with_values(base__omega_slip_time=0.15)
    a, b = simulate(slipping, engine='compiled'), simulate_interpreted(slipping)
    for name, arr in a.data.items():
        assert np.array_equal(arr, b.data[name]), name
    assert not np.array_equal(a.data['omega'], simulate(config, engine='compiled').data['omega'])
