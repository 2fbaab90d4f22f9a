"""Issue 22: a base the controller does not know (skid steer, deadband, biases) and offset_ism."""

import json
import math

import numpy as np
import pytest

from fsmc_ros.cli import main
from fsmc_ros.core.base import turn_deadband, VelocityBase
from fsmc_ros.core.config import ConfigError, load_config, parse_overrides
from fsmc_ros.core.kinematic import KinematicController, PSI_HAT, Z1, Z2
from fsmc_ros.core.metrics import compute_metrics, STEADY_WINDOW_S
from fsmc_ros.core.params import BaseParams, KinematicParams, LimitParams, PlantParams
from fsmc_ros.core.params import RobotParams
from fsmc_ros.core.simulation import simulate, simulate_interpreted
from fsmc_ros.studies.study import draw_samples, StudyRanges

ROBOT = RobotParams(wheel_radius=0.05, half_track=0.15)


def _base(dt=0.001, **kw):
    return VelocityBase(ROBOT, BaseParams(**kw), PlantParams(substeps=1), None, dt)


def test_turn_deadband_values():
    # dz(u, s) = sign(u) max(|u| - s, 0)
    assert turn_deadband(0.3, 0.1) == pytest.approx(0.2)
    assert turn_deadband(-0.3, 0.1) == pytest.approx(-0.2)
    assert turn_deadband(0.05, 0.1) == 0.0 and turn_deadband(-0.1, 0.1) == 0.0
    assert turn_deadband(0.3, 0.0) == 0.3


@pytest.mark.parametrize('icr', [0.0, 0.2, -0.1])
def test_skid_base_moves_as_the_icr_model_says(icr):
    # No lag, delay or limiter: from the first step the base moves with the constant body
    # velocities v = g_v v_c + b_v = 0.8 * 0.5 + 0.02 = 0.42 m/s,
    # omega = g_w dz(omega_c, s) + b_w = 0.5 * (0.6 - 0.1) + 0.05 = 0.3 rad/s,
    # v_y = -icr omega. From the origin at heading 0 the pose at t is the exact arc
    # x = (v sin(wt) + v_y (cos(wt) - 1)) / w, y = (v (1 - cos(wt)) + v_y sin(wt)) / w.
    b = _base(v_gain=0.8, omega_gain=0.5, omega_stiction=0.1, v_bias=0.02, omega_bias=0.05,
              icr_offset=icr, odometry='truth')
    b.reset(0.0, 0.0, 0.0)
    n = 2000
    for k in range(n):
        b.step(k * 0.001, 0.001, 0.5, 0.6)
    t, v, w = n * 0.001, 0.42, 0.3
    vy = -icr * w
    x = (v * math.sin(w * t) + vy * (math.cos(w * t) - 1.0)) / w
    y = (v * (1.0 - math.cos(w * t)) + vy * math.sin(w * t)) / w
    assert b.state[0] == pytest.approx(x, abs=1e-9)
    assert b.state[1] == pytest.approx(y, abs=1e-9)
    assert b.state[2] == pytest.approx(w * t, abs=1e-12)
    # base.odometry: truth reports the true pose and body velocities
    ox, oy, oth, ov, ow = b.odometry(0.001)
    assert (ox, oy, oth) == b.state[:3]
    assert ov == pytest.approx(v, abs=1e-12) and ow == pytest.approx(w, abs=1e-12)


def test_encoder_odometry_does_not_see_what_the_wheels_do_not_do():
    # omega_gain 0.5: the wheels command 0.4 rad/s, the base turns 0.2; the encoders say 0.4
    b = _base(omega_gain=0.5)
    b.reset(0.0, 0.0, 0.0)
    first = True
    for k in range(1000):
        b.step(k * 0.001, 0.001, 0.0, 0.4)
        reading = b.odometry(None if first else 0.001)
        first = False
    assert b.state[2] == pytest.approx(0.2, abs=1e-9)
    assert reading[2] == pytest.approx(0.4, abs=1e-9)


def test_a_command_inside_the_deadband_does_not_turn_the_base():
    b = _base(omega_stiction=0.1, odometry='truth')
    b.reset(0.0, 0.0, 0.0)
    for k in range(500):
        b.step(k * 0.001, 0.001, 0.2, 0.09)
    assert b.state[2] == 0.0
    assert b.state[1] == 0.0 and b.state[0] == pytest.approx(0.1, abs=1e-12)


def test_compiled_loop_equals_the_interpreted_one_with_every_new_parameter():
    cfg = load_config('skid_base.yaml', {'scenario.duration': 8.0,
                                         'base.encoder_ticks_per_rev': 512,
                                         'base.odometry': 'encoders', 'base.v_bias': 0.01,
                                         'plant.odom_noise_xy': 0.002})
    a, b = simulate(cfg, engine='compiled'), simulate_interpreted(cfg)
    assert a.engine == 'compiled'
    for name, series in b.data.items():
        assert np.array_equal(a[name], series), name


def test_offset_ism_removes_what_the_other_laws_keep_on_the_skid_base():
    cfg = load_config('skid_base.yaml')
    got = {law: simulate(cfg.with_values(kinematic__law=law)).metrics()
           for law in ('offset_ism', 'coupled', 'kanayama')}
    assert got['offset_ism']['steady_position_error'] <= 0.01
    for law in ('coupled', 'kanayama'):
        assert got[law]['steady_position_error'] > 0.1, law
    # its estimates are recorded: the heading offset of a 0.2 m ICR on a 1 m circle,
    # atan(0.2 / 1) = 0.197 rad
    r = simulate(cfg)
    assert r['psi_hat'][-1] == pytest.approx(math.atan(0.2), abs=0.02)
    assert r['d_omega_hat'][-1] > 0.1  # the turn deficit needs more turn command


def test_offset_ism_on_real_base_classes_within_the_limits():
    # omega_gain 0.6, icr 0.15 m, stiction 0.1 rad/s, biases 0.05 m/s, 0.1 rad/s
    cfg = load_config('real_base.yaml', parse_overrides([
        'base.odometry:=truth', 'base.omega_gain:=0.6', 'base.v_gain:=1.2',
        'base.icr_offset:=0.15', 'base.omega_stiction:=0.1', 'base.v_bias:=0.05',
        'base.omega_bias:=0.1']))
    assert simulate(cfg).metrics()['steady_position_error'] <= 0.01
    coupled = simulate(cfg.with_values(kinematic__law='coupled')).metrics()
    assert coupled['steady_position_error'] > 0.05


def _controller(limits=LimitParams()):
    return KinematicController(KinematicParams(law='offset_ism', ism_k=1.0, ism_lambda=0.5,
                                               ism_d_max=0.2, ism_offset=0.3),
                               limits=limits, robot=ROBOT)


def test_offset_ism_integrates_the_point_error_and_resets():
    # robot 0.1 m behind the reference on a straight line, heading 0: e = (0.1, 0) at P
    kc = _controller()
    out = kc.step(0.0, 0.02, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0)
    assert kc._state[Z1] == pytest.approx(0.1 * 0.02) and kc._state[Z2] == 0.0
    # v_c = f1 + lambda e1 + K (e1 + lambda z1), z1 = 0 at this step
    assert out.v_c == pytest.approx(0.5 * 0.1 + 1.0 * 0.1)
    for _ in range(10_000):
        kc.step(0.0, 0.02, 0.0, 0.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0)
    # |K lambda z| <= ism_d_max
    assert kc._state[Z1] == pytest.approx(0.2 / 0.5)
    kc.reset_integrals()
    assert kc._state[Z1] == kc._state[Z2] == kc._state[PSI_HAT] == 0.0


def test_offset_ism_does_not_wind_up_against_a_limit():
    kc = _controller(LimitParams(v_max=0.01, omega_max=1.0))
    for _ in range(100):
        out = kc.step(0.0, 0.02, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0)
    assert out.saturated and out.v_c == pytest.approx(0.01)
    assert kc._state[Z1] == 0.0  # it would only push v further past v_max
    # an error that lowers the command integrates while cut: z1 = 0.3, e1 = -0.05:
    # v = 1.5 (-0.05) + 0.5 * 0.3 = 0.075 > v_max, and e1 lowers it
    kc._state[Z1] = 0.3
    out = kc.step(0.0, 0.02, 0.0, 0.0, 0.0, 0.0, 0.0, -0.05, 0.0, 0.0, 0.0, 0.0)
    assert out.saturated
    assert kc._state[Z1] == pytest.approx(0.3 - 0.05 * 0.02)


def test_steady_position_error_is_the_mean_over_the_last_window():
    t = np.arange(0.0, 60.0 + 1e-9, 0.5)
    e = np.where(t >= 60.0 - STEADY_WINDOW_S, 0.02, 1.0)
    zero = np.zeros_like(t)
    m = compute_metrics({'t': t, 'x_e': e, 'y_e': zero, 'theta_e': zero, 'v_c': zero,
                         'omega_c': zero, 'v': zero}, (math.inf, math.inf))
    assert m['steady_position_error'] == pytest.approx(0.02)
    # a 10 s run: its last quarter
    t = np.arange(0.0, 10.0 + 1e-9, 0.5)
    e = np.where(t >= 7.5, 0.03, 1.0)
    zero = np.zeros_like(t)
    m = compute_metrics({'t': t, 'x_e': e, 'y_e': zero, 'theta_e': zero, 'v_c': zero,
                         'omega_c': zero, 'v': zero}, (math.inf, math.inf))
    assert m['steady_position_error'] == pytest.approx(0.03)


def test_parameter_overrides_the_ros_way(capsys):
    assert parse_overrides(['base.omega_gain:=0.6', 'base.odometry:=truth']) == {
        'base.omega_gain': 0.6, 'base.odometry': 'truth'}
    assert main(['sim', '--config', 'config/skid_base.yaml', '-p', 'scenario.duration:=4',
                 '-p', 'base.omega_gain:=0.7', '--json']) == 0
    assert json.loads(capsys.readouterr().out)['duration'] == 4.0
    for bad in ('base.omega_gain:=7', 'base.omega_gain=0.6', 'nosuch.thing:=1',
                'base.omega_gain:=[1, 2]'):
        capsys.readouterr()
        assert main(['sim', '--config', 'config/skid_base.yaml', '-p', bad]) == 2, bad
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith('fsmc: error:'), (bad, err)
    with pytest.raises(ConfigError):
        parse_overrides([':=1'])


def test_study_draws_the_base_classes_when_asked(capsys):
    cfg = load_config('real_base.yaml')
    plain = draw_samples(20, 3, cfg, StudyRanges.for_config(cfg))
    ranges = StudyRanges(**{**StudyRanges.for_config(cfg).describe(), 'base_errors': True})
    drawn = draw_samples(20, 3, cfg, ranges)
    # what a study without them draws is unchanged
    assert np.array_equal(plain.spec.initial_error, drawn.spec.initial_error)
    assert plain.spec.omega_gain is None
    s = drawn.spec
    assert np.all((s.omega_gain >= 0.5) & (s.omega_gain <= 1.2))
    assert np.all((s.v_gain >= 0.8) & (s.v_gain <= 1.2))
    assert np.all((s.icr_offset >= 0.0) & (s.icr_offset <= 0.15))
    assert np.all(np.abs(s.v_bias) <= 0.05) and np.all(np.abs(s.omega_bias) <= 0.1)
    assert np.all((s.omega_stiction >= 0.0) & (s.omega_stiction <= 0.1))
    # a run of the batch is the single run of its own config
    run = s.run_config(cfg, 4)
    assert run.base.omega_gain == float(s.omega_gain[4])
    assert main(['study', '--base-errors', 'classes', '--runs', '2']) == 2
    assert 'velocity base' in capsys.readouterr().err
    # a velocity base's study runs its config's duration and step (no --duration, --dt)
    assert main(['study', '--config', 'skid_base.yaml', '--base-errors', 'classes',
                 '--trajectory', 'circle', '--runs', '2', '--no-progress']) == 0
    assert '2 runs of 60 s at dt = 0.02 s' in capsys.readouterr().out


def test_offset_ism_integrates_the_turn_while_only_the_speed_is_at_its_limit():
    # the point is 0.2 m behind and 0.2 m to the left: v_c is cut to v_max, omega is only
    # scaled with it (curvature kept) and below omega_max, so z2 integrates on
    kc = _controller(LimitParams(v_max=0.05, omega_max=5.0))
    out = kc.step(0.0, 0.02, 0.0, 0.0, 0.0, 0.0, 0.0, 0.2, 0.2, 0.0, 0.0, 0.0)
    assert out.saturated and out.v_c == pytest.approx(0.05) and 0.0 < out.omega_c < 5.0
    assert kc._state[Z1] == 0.0
    assert kc._state[Z2] == pytest.approx(0.2 * 0.02)


def _route_end(config):
    from fsmc_ros.core.path import load_waypoints, path_reference_from_config
    from fsmc_ros.core.path_sim import simulate_path
    ref = path_reference_from_config(load_waypoints('config/routes/s_turns.csv'), config)
    run = simulate_path(config, ref)
    r = run.result
    final = math.hypot(ref.goal[0] - r['x_true'][-1], ref.goal[1] - r['y_true'][-1])
    return run.status, final


@pytest.mark.parametrize('extra', [['base.v_bias:=0.05'], ['base.omega_bias:=0.1'],
                                   ['base.omega_stiction:=0.1', 'base.omega_bias:=-0.1',
                                    'base.omega_gain:=0.5', 'base.v_gain:=0.8',
                                    'base.v_bias:=-0.05']])
def test_arrival_holds_the_goal_against_biases_with_its_observer(extra):
    cfg = load_config('real_base.yaml', parse_overrides(['base.odometry:=truth', *extra]))
    assert cfg.path.observer_tau > 0.0
    status, final = _route_end(cfg)
    assert status.reached_t is not None and final <= cfg.path.goal_tolerance
    # without the observer the hold is proportional: a drift at zero command leaves its
    # point b_v / k_rho = 5 cm from where the hold began
    if extra == ['base.v_bias:=0.05']:
        status, without = _route_end(cfg.with_values(path__observer_tau=0.0))
        assert without > 2.0 * final


def test_skid_base_reaches_the_goal_of_a_route():
    cfg = load_config('skid_base.yaml')
    status, final = _route_end(cfg)
    assert status.reached_t is not None and final <= cfg.path.goal_tolerance


@pytest.mark.parametrize('omega_r', [0.3, 0.0, -0.5])
def test_advance_reference_follows_the_reference_unicycle(omega_r):
    from fsmc_ros.core.trajectory import advance_reference
    # the exact arc: integrate x' = v cos(theta), y' = v sin(theta), theta' = omega finely
    x, y, th = 1.0, -2.0, 0.4
    n, delta = 20000, 0.05
    h = delta / n
    xi, yi, ti = x, y, th
    for _ in range(n):
        mid = ti + 0.5 * h * omega_r
        xi, yi, ti = xi + 0.3 * h * math.cos(mid), yi + 0.3 * h * math.sin(mid), \
            ti + h * omega_r
    got = advance_reference(x, y, th, 0.3, omega_r, delta)
    assert got == pytest.approx((xi, yi, ti), abs=1e-12)
    assert advance_reference(x, y, th, 0.3, omega_r, 0.0) == (x, y, th)
    back = advance_reference(*got, 0.3, omega_r, -delta)
    assert back == pytest.approx((x, y, th), abs=1e-12)
