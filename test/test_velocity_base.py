"""The velocity-controlled base: exact unit tests of its parts, closed loops on the configs."""

import json
import math

import numpy as np
import pytest

from fsmc_ros.cli import main
from fsmc_ros.core.base import encoder_angle, SpeedLimiter, VelocityBase
from fsmc_ros.core.batch import simulate_batch
from fsmc_ros.core.config import load_config
from fsmc_ros.core.discrete import discrete_gain_bound, stability_warnings
from fsmc_ros.core.kinematic import KinematicController
from fsmc_ros.core.params import BaseParams, KinematicParams, LimitParams, PlantParams
from fsmc_ros.core.params import RobotParams
from fsmc_ros.core.simulation import simulate
from fsmc_ros.core.trajectory import auto_time_scale, PATHS, Trajectory

ROBOT = RobotParams(wheel_radius=0.05, half_track=0.15)


def test_speed_limiter_jerk_then_acceleration_then_velocity():
    # v_max 1 m/s, a_max 2 m/s^2, j_max 10 m/s^3, dt 0.1 s, from rest towards 5 m/s.
    # Jerk lets the acceleration change by 10 * 0.1 = 1 m/s^2 a step: a = 1, 2, 3, ...;
    # the acceleration limit holds it at 2 m/s^2 (0.2 m/s a step) from the third step;
    # the velocity limit cuts 1.1 to 1.0:  0.1, 0.3, 0.5, 0.7, 0.9, 1.0.
    lim = SpeedLimiter(1.0, 2.0, 10.0)
    u0 = u1 = 0.0
    out = []
    for _ in range(6):
        u = lim.limit(5.0, u0, u1, 0.1)
        out.append(u)
        u0, u1 = u, u0
    assert out == pytest.approx([0.1, 0.3, 0.5, 0.7, 0.9, 1.0], abs=1e-12)


def test_speed_limiter_without_limits_passes_the_command():
    assert SpeedLimiter().limit(-3.25, 1.0, 2.0, 0.02) == -3.25


def _base(**kw):
    sub = kw.pop('substeps', 1)
    dt = kw.pop('dt', 0.02)
    return VelocityBase(ROBOT, BaseParams(**kw), PlantParams(substeps=sub), None, dt)


def test_wheel_lag_is_the_exact_first_order_response():
    # T = 0.1 s, v = 0.5 m/s: w_sp = 0.5 / 0.05 = 10 rad/s; w(t) = 10 (1 - e^(-t/T)) and
    # phi(t) = 10 (t - T (1 - e^(-t/T))) at every step, whatever the step.
    b = _base(wheel_time_constant=0.1)
    b.reset(0.0, 0.0, 0.0)
    for k in range(1, 11):
        b.step((k - 1) * 0.02, 0.02, 0.5, 0.0)
        t = k * 0.02
        assert b.state[3] == pytest.approx(10.0 * (1.0 - math.exp(-t / 0.1)), rel=1e-12)
        assert b.state[5] == pytest.approx(10.0 * (t - 0.1 * (1.0 - math.exp(-t / 0.1))),
                                           rel=1e-12)
    # Straight ahead: x is the wheel angle times R, to the accuracy of RK4 on e^(-t/T).
    assert b.state[0] == pytest.approx(0.05 * b.state[5], rel=1e-5)


def test_command_delay_in_steps_and_seconds():
    # dt = 20 ms, 2 substeps (h = 10 ms): delay 2 steps + 10 ms = 5 internal steps = 50 ms.
    # The wheels (no lag) stand still until t = 50 ms, then turn at 10 rad/s: after 3 steps
    # (60 ms) the wheel angle is 10 rad/s * 10 ms = 0.1 rad.
    b = _base(delay_steps=2, delay=0.01, substeps=2)
    b.reset(0.0, 0.0, 0.0)
    angles = []
    for k in range(4):
        b.step(k * 0.02, 0.02, 0.5, 0.0)
        angles.append(b.state[5])
    assert angles[:2] == [0.0, 0.0]
    assert angles[2] == pytest.approx(0.1, abs=1e-12)
    assert angles[3] == pytest.approx(0.3, abs=1e-12)


def test_encoder_quantization():
    q = math.pi / 2  # 4 ticks per revolution
    assert encoder_angle(1.0, 4) == 0.0
    assert encoder_angle(2.0, 4) == pytest.approx(q)
    assert encoder_angle(-0.1, 4) == pytest.approx(-q)
    assert encoder_angle(2.0, 0) == 2.0
    arr = encoder_angle(np.array([1.0, 2.0, 2.0]), np.array([4, 4, 0]), lib=np.__name__ and
                        __import__('fsmc_ros.core.mathlib', fromlist=['ARRAY']).ARRAY)
    assert arr == pytest.approx([0.0, q, 2.0])


def test_odometry_integrates_the_quantized_ticks():
    # 1024 ticks: one tick is 2 pi / 1024 rad of wheel, 0.05 * 2 pi / 1024 m of travel.
    b = _base(encoder_ticks_per_rev=1024)
    b.reset(0.0, 0.0, 0.0)
    for k in range(50):
        b.step(k * 0.02, 0.02, 0.3, 0.0)
        x, y, th, v, w = b.odometry(0.02)
    tick = 2.0 * math.pi / 1024
    assert x == pytest.approx(0.05 * math.floor(b.state[5] / tick) * tick, abs=1e-12)
    assert y == 0.0 and th == 0.0
    assert abs(b.state[0] - x) < 0.05 * tick + 1e-12   # within one tick of the truth


def test_slip_makes_the_odometry_drift_from_the_truth():
    # 10 % slip on both wheels, 0.5 m/s for 1 s: the base moves 0.45 m, odometry says 0.5 m.
    b = _base(slip_right=0.1, slip_left=0.1)
    b.reset(0.0, 0.0, 0.0)
    for k in range(50):
        b.step(k * 0.02, 0.02, 0.5, 0.0)
        x = b.odometry(0.02)[0]
    assert b.state[0] == pytest.approx(0.45, abs=1e-12)
    assert x == pytest.approx(0.5, abs=1e-12)
    # Right wheel slipping only: the base turns right, omega = R (0.9 - 1) w / (2 L).
    b = _base(slip_right=0.1)
    b.reset(0.0, 0.0, 0.0)
    for k in range(50):
        b.step(k * 0.02, 0.02, 0.5, 0.0)
        th_odom = b.odometry(0.02)[2]
    assert b.state[2] == pytest.approx(-0.1 * 10.0 * 0.05 / 0.3, rel=1e-12)
    assert th_odom == 0.0


def test_discrete_gain_bound_values():
    assert discrete_gain_bound(0) == pytest.approx(2.0)
    assert discrete_gain_bound(1) == pytest.approx(1.0)
    assert discrete_gain_bound(2) == pytest.approx(2.0 * math.sin(math.pi / 10))


def test_paper_gains_at_20_ms_warn_and_real_base_gains_do_not():
    paper = load_config(None, {'scenario.dt': 0.02, 'kinematic.law': 'coupled'})
    lines = stability_warnings(paper, 2.0)
    assert any('alpha + beta' in s for s in lines) and any('mu_v' in s for s in lines)
    assert stability_warnings(load_config(None), 2.0) == []
    for dt in (0.05, 0.02, 0.01):
        for law in ('coupled', 'kanayama'):
            cfg = load_config('real_base.yaml', {'scenario.dt': dt, 'kinematic.law': law,
                                                 'base.delay_steps': 2})
            assert stability_warnings(cfg, 0.5) == []


def test_retiming_keeps_the_path_and_scales_the_derivatives():
    t = np.linspace(0.0, 20.0, 401)
    fast = Trajectory('sine', 'consistent')
    slow = fast.retimed(4.0)
    a, b = fast.evaluate(t / 4.0), slow.evaluate(t)
    assert np.allclose(b.x_r, a.x_r) and np.allclose(b.y_r, a.y_r)
    assert np.allclose(b.theta_r, a.theta_r)
    assert np.allclose(b.v_r, a.v_r / 4.0) and np.allclose(b.omega_r, a.omega_r / 4.0)
    assert np.allclose(b.v_r_dot, a.v_r_dot / 16.0)
    assert np.allclose(b.omega_r_dot, a.omega_r_dot / 16.0)
    # Auto: the sine's 2.24 m/s peak against 0.8 x 0.5 m/s gives s = sqrt(5) / 0.4.
    ts = auto_time_scale(fast, {'v': 0.5}, 60.0, 0.15, 0.05, 0.8)
    assert ts.scale == pytest.approx(math.sqrt(5.0) / 0.4, rel=1e-6) and ts.limit == 'v'
    assert auto_time_scale(fast, {}, 60.0, 0.15, 0.05).scale == 1.0


def test_anti_windup_freezes_g_hat_while_the_command_is_cut():
    p = KinematicParams(law='coupled', k1=50.0)
    free = KinematicController(p)  # s2 = x_e = 0.5 m, s2_dot = v_r = 2 m/s: rules PM, PM fire
    cut = KinematicController(p, limits=LimitParams(v_max=0.1))
    for kin in (free, cut):
        for k in range(50):
            kin.step(k * 0.02, 0.02, 0.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 2.0, 0.0)
    assert free.g_hat > 0.0 and cut.g_hat == 0.0


def test_specific_uses_the_papers_initial_error_everywhere():
    r = simulate(load_config(None, {'scenario.trajectory': 'specific',
                                    'scenario.duration': 0.01}))
    ref = Trajectory('specific').evaluate(0.0)
    assert (ref.x_r - r.x[0], ref.y_r - r.y[0]) == pytest.approx((3.0, 2.0))


def test_batch_of_velocity_bases_equals_single_runs():
    base = load_config('real_base.yaml', {'scenario.duration': 4.0,
                                          'scenario.trajectory': 'sine'})
    runs = [base, base.with_values(base__wheel_time_constant=0.08, base__delay=0.015,
                                   base__slip_right=0.05, plant__odom_noise_xy=0.002,
                                   plant__noise_seed=3,
                                   scenario__initial_error=[0.5, -0.3, 0.2]),
            base.with_values(base__encoder_ticks_per_rev=0, base__delay_steps=0)]
    batch = simulate_batch(runs)
    for i, cfg in enumerate(runs):
        single = simulate(cfg)
        for name, arr in batch.run(i).items():
            assert np.allclose(arr, single[name], rtol=0.0, atol=1e-12), name


CASES = [(cfg, tr) for cfg in ('real_base.yaml', 'large_base.yaml')
         for tr in PATHS + ('circle_cw',)]


@pytest.mark.parametrize('cfg,trajectory', CASES)
def test_closed_loop_converges_within_the_limits(cfg, trajectory):
    over = {'scenario.trajectory': trajectory.replace('_cw', '')}
    config = load_config(cfg, over)
    if trajectory == 'circle_cw':
        config = config.with_values(scenario__omega_r=-config.scenario.omega_r)
    for law in ('coupled', 'kanayama'):
        m = simulate(config.with_values(kinematic__law=law)).metrics()
        assert m['final_position_error'] < 0.05, law
        assert m['max_abs_v_c'] <= config.base.v_max, law
        assert m['max_abs_omega_c'] <= config.base.omega_max, law
        assert not m['diverged']


@pytest.mark.parametrize('dt', [0.05, 0.01])
@pytest.mark.parametrize('trajectory', ['circle', 'sine', 'figure8', 'line'])
def test_real_base_converges_at_other_rates_with_two_steps_of_delay(dt, trajectory):
    for law in ('coupled', 'kanayama'):
        config = load_config('real_base.yaml', {'scenario.dt': dt, 'kinematic.law': law,
                                                'base.delay_steps': 2,
                                                'scenario.trajectory': trajectory})
        m = simulate(config).metrics()
        assert m['final_position_error'] < 0.05 and not m['diverged'], law


def test_sim_reports_a_diverged_run(capsys):
    rc = main(['sim', '--reference', 'consistent', '--config', 'clockwise.yaml',
               '--duration', '6', '--json'])
    out, err = capsys.readouterr()
    assert rc == 0 and json.loads(out)['diverged'] is True
    assert sum('diverged' in line for line in err.splitlines()) == 1


def test_sim_says_once_that_the_reference_is_retimed(capsys):
    rc = main(['sim', '--config', 'real_base.yaml', '--trajectory', 'sine', '--duration',
               '1', '--json'])
    out, err = capsys.readouterr()
    m = json.loads(out)
    assert rc == 0 and m['time_scale'] == pytest.approx(math.sqrt(5.0) / 0.4, rel=1e-6)
    assert sum('re-timed' in line for line in err.splitlines()) == 1
    assert m['plant_model'] == 'velocity' and m['max_abs_tau'] is None
