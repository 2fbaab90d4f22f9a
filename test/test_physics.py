"""The MuJoCo plant (plant.model: mujoco) against hand-computed physics, and its errors."""

import argparse
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from fsmc_ros.core.config import load_config
from fsmc_ros.core.params import ConfigError

pytest.importorskip('mujoco')

from fsmc_ros.physics.model import build_model  # noqa: E402
from fsmc_ros.physics.plant import MujocoPlant  # noqa: E402
from fsmc_ros.physics.simulation import simulate  # noqa: E402

HERE = os.path.dirname(__file__)
PAPER_ROBOT = os.path.join(HERE, '..', 'config', 'mujoco_paper_robot.yaml')
SKID_STEER = os.path.join(HERE, '..', 'config', 'mujoco_skid_steer.yaml')
G = 9.81  # [m/s^2]


def _plant(path, **dotted):
    config = load_config(path, dotted)
    return MujocoPlant(config), config


def _wheel_rim_speed(plant, config):
    """R (w_r + w_l) / 2 [m/s] from the wheel joints."""
    w_r, w_l = plant.wheel_speeds()
    return config.robot.wheel_radius * 0.5 * (w_r + w_l)


def test_the_paper_robot_has_the_papers_mass_and_inertia():
    config = load_config(PAPER_ROBOT)
    m = build_model(config).model
    assert sum(m.body_mass) == pytest.approx(config.robot.mass, abs=1e-6)
    # the whole robot's yaw inertia about base_link's vertical axis: the paper's I
    import mujoco
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    izz = 0.0
    for b in range(1, m.nbody):
        r = d.xipos[b] - d.xpos[1]
        rot = d.ximat[b].reshape(3, 3)
        inertia = rot @ np.diag(m.body_inertia[b]) @ rot.T
        izz += inertia[2, 2] + m.body_mass[b] * (r[0] ** 2 + r[1] ** 2)
    assert izz == pytest.approx(config.robot.inertia, rel=1e-3)


def test_the_diff_drive_rolls_at_r_times_the_wheel_speed_on_flat_ground():
    # torques: both wheels forward, a slow turn; the body speed is what the wheels roll
    plant, config = _plant(PAPER_ROBOT, **{'disturbance.r_v.shape': 'none',
                                           'disturbance.r_omega.shape': 'none'})
    plant.reset(0.0, 0.0, 0.3)
    dt = config.scenario.dt
    for k in range(2000):
        plant.step(k * dt, dt, 0.06, 0.05)
    v = plant.true_pose()[3]
    assert v > 0.5   # it moves
    assert v == pytest.approx(_wheel_rim_speed(plant, config), rel=0.02)
    # and it turns at R (w_r - w_l) / (2 L): no slip sideways
    w_r, w_l = plant.wheel_speeds()
    omega = config.robot.wheel_radius * (w_r - w_l) / (2 * config.robot.half_track)
    assert plant.true_pose()[4] == pytest.approx(omega, rel=0.02)


def test_the_diff_drive_on_velocity_servos_follows_the_command():
    plant, config = _plant(PAPER_ROBOT, **{'plant.actuation': 'velocity',
                                           'physics.servo_kp': 2.0, 'physics.servo_kv': 0.2,
                                           'physics.servo_torque_max': 0.5,
                                           'disturbance.dv.shape': 'none',
                                           'disturbance.domega.shape': 'none'})
    plant.reset(0.0, 0.0, 0.0)
    dt = config.scenario.dt
    for k in range(3000):
        plant.step(k * dt, dt, 0.4, 0.0)
    assert plant.true_pose()[3] == pytest.approx(0.4, rel=0.02)
    assert _wheel_rim_speed(plant, config) == pytest.approx(0.4, rel=0.02)


def test_the_torque_physics_matches_the_papers_model_within_the_wheels_inertia():
    # eq. 40 with massless wheels against the engine: the wheels' 2 I_w / R^2 = 0.1 kg is
    # the only difference (2.5 % of m), so v within 3 %, omega within 1 %
    from fsmc_ros.core.plant import Plant
    plant, config = _plant(PAPER_ROBOT, **{'disturbance.r_v.shape': 'none',
                                           'disturbance.r_omega.shape': 'none'})
    model = Plant(config.robot, config.plant)
    plant.reset(0.0, 0.0, 0.0)
    model.reset(0.0, 0.0, 0.0)
    dt = config.scenario.dt
    for k in range(2000):
        tau_r = 0.1 + 0.05 * math.sin(k * dt)
        plant.step(k * dt, dt, tau_r, 0.05)
        model.step(k * dt, dt, tau_r, 0.05)
    _, _, _, v, omega = plant.true_pose()
    assert v == pytest.approx(model.state[3], rel=0.03)
    assert omega == pytest.approx(model.state[4], rel=0.01)


def test_the_skid_steer_turns_at_less_than_its_wheels_command():
    plant, config = _plant(SKID_STEER, **{'disturbance.dv.shape': 'none',
                                          'disturbance.domega.shape': 'none'})
    plant.reset(0.0, 0.0, 0.0)
    dt = config.scenario.dt
    rates = []
    for k in range(400):   # 8 s at a constant command
        plant.step(k * dt, dt, 0.3, 0.5)
        rates.append(plant.true_pose()[4])
    steady = float(np.mean(rates[-100:]))
    # it turns the commanded way, but its wheels skid: well below 0.5 rad/s
    assert 0.05 < steady < 0.9 * 0.5
    # the wheels themselves turn at the commanded differential (the servo holds them)
    w_r, w_l = plant.wheel_speeds()
    commanded = config.robot.wheel_radius * (w_r - w_l) / (2 * config.robot.half_track)
    assert commanded == pytest.approx(0.5, rel=0.05)


def test_a_slope_rolls_the_unpowered_diff_drive_downhill():
    # zero torque, heading downhill on a 0.05 rad slope towards +y: it rolls at
    # a = g sin(alpha) m / (m + 2 I_w / R^2), hand-computed
    slope, direction = 0.05, math.pi / 2
    plant, config = _plant(PAPER_ROBOT, **{'physics.slope': slope,
                                           'physics.slope_direction': direction,
                                           'disturbance.r_v.shape': 'none',
                                           'disturbance.r_omega.shape': 'none'})
    plant.reset(0.0, 0.0, direction)
    dt = config.scenario.dt
    for k in range(1000):
        plant.step(k * dt, dt, 0.0, 0.0)
    x, y, theta, v, _ = plant.true_pose()
    m_eff = 4.0 + 2 * (0.5 * 0.1 * 0.03 ** 2) / 0.03 ** 2
    a = G * math.sin(slope) * 4.0 / m_eff
    assert y == pytest.approx(0.5 * a * 1.0 ** 2, rel=0.02)
    assert abs(x) < 1e-3 and theta == pytest.approx(direction, abs=1e-3)


def test_a_slope_drifts_the_skid_steer_downhill_while_it_skids():
    # turning in place on a 4 degree slope that descends towards -y: skidding tyres have no
    # grip to spare, and the robot slides downhill; on flat ground it stays put
    plant, config = _plant(SKID_STEER, **{'physics.slope': 0.07,
                                          'physics.slope_direction': -math.pi / 2,
                                          'disturbance.dv.shape': 'none',
                                          'disturbance.domega.shape': 'none'})
    flat, _ = _plant(SKID_STEER, **{'disturbance.dv.shape': 'none',
                                    'disturbance.domega.shape': 'none'})
    dt = config.scenario.dt
    for p in (plant, flat):
        p.reset(0.0, 0.0, 0.0)
        for k in range(250):
            p.step(k * dt, dt, 0.0, 0.5)
    assert math.hypot(*flat.true_pose()[:2]) < 0.01
    x, y = plant.true_pose()[:2]
    assert y < -0.04 and abs(x) < 0.5 * abs(y)   # downhill, more than across
    assert plant.true_pose()[2] > 0.5            # while it turns


def test_a_payload_adds_its_mass_where_it_is_put():
    import mujoco
    config = load_config(SKID_STEER, {'physics.payload_mass': 15.0,
                                      'physics.payload_offset': [0.2, -0.1, 0.25]})
    m = build_model(config).model
    assert sum(m.body_mass) == pytest.approx(65.0, abs=1e-6)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    payload = m.body('payload').id
    np.testing.assert_allclose(d.xipos[payload] - d.xpos[m.body('base_link').id],
                               [0.2, -0.1, 0.25], atol=1e-9)


def test_friction_sets_the_wheels_and_the_floor_and_not_the_casters():
    config = load_config(PAPER_ROBOT, {'physics.friction': 0.4})
    m = build_model(config).model
    assert m.geom_friction[m.geom('floor').id, 0] == 0.4
    assert m.geom_friction[m.geom('left_wheel').id, 0] == 0.4
    assert m.geom_friction[m.geom('front_caster').id, 0] == 0.0


def test_the_commands_delay_is_whole_control_steps_plus_physics_steps():
    # base.delay_steps 1 (50 Hz) and base.delay 5 ms: the set point moves 25 physics steps
    # after the command
    plant, config = _plant(SKID_STEER, **{'base.delay': 0.005,
                                          'disturbance.dv.shape': 'none',
                                          'disturbance.domega.shape': 'none'})
    assert (plant._delay_steps, plant._delay_split) == (1, 5)
    plant.reset(0.0, 0.0, 0.0)
    dt = config.scenario.dt
    plant.step(0.0, dt, 0.5, 0.0)
    assert np.all(plant.data.ctrl == 0.0)   # still the command before
    limited = plant.limited[0]   # the limiter's first output: 1 m/s^2 x 20 ms
    assert limited == pytest.approx(0.02)
    plant.step(dt, dt, 0.5, 0.0)
    # it took over 5 ms into the second step, and holds to its end
    np.testing.assert_allclose(plant.data.ctrl, limited / config.robot.wheel_radius)


def test_encoder_odometry_reads_the_wheels_and_truth_the_body():
    plant, config = _plant(SKID_STEER, **{'base.odometry': 'encoders',
                                          'disturbance.dv.shape': 'none',
                                          'disturbance.domega.shape': 'none'})
    plant.reset(0.0, 0.0, 0.0)
    dt = config.scenario.dt
    plant.odometry(None)
    for k in range(200):
        plant.step(k * dt, dt, 0.3, 0.4)
        odom = plant.odometry(dt)
    true = plant.true_pose()
    # the wheels turn more than the skidding body: wheel odometry over-counts the turn
    assert odom[2] > true[2] + 0.2


def test_an_unstable_run_is_reported_diverged_not_a_crash():
    # the paper's chain without its motors' limit asks ~700 N*m of 4.5e-5 kg m^2 wheels:
    # the engine's state blows up; the run reads NaN from then on and its metrics say so
    config = load_config(PAPER_ROBOT, {'physics.motor_torque_max': 0.0,
                                       'dynamic.tau_max': math.inf,
                                       'scenario.duration': 4.0})
    result = simulate(config)
    metrics = result.metrics()
    assert metrics['diverged'] is True
    assert result.engine == 'physics'


@pytest.mark.parametrize('dotted, message', [
    ({'plant.mjcf': 'robots/none.xml'}, 'plant.mjcf: file not found: robots/none.xml'),
    ({'plant.left_wheel_joints': ['left_wheel']}, "no joint 'left_wheel'"),
    ({'plant.right_wheel_joints': ['left_wheel_joint']}, 'named twice'),
    ({'scenario.dt': 0.0015}, 'not a whole number of physics.timestep'),
])
def test_a_bad_robot_is_one_clear_error(dotted, message):
    with pytest.raises(ConfigError, match=message.replace('(', r'\(')):
        MujocoPlant(load_config(PAPER_ROBOT, dotted))


def test_fsmc_sim_refuses_a_bad_robot_with_one_line(tmp_path):
    out = subprocess.run([sys.executable, '-m', 'fsmc_ros.cli', 'sim', '--config', PAPER_ROBOT,
                          '-p', 'plant.left_wheel_joints:=[wheel_l]'], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('fsmc: error: ') and 'wheel_l' in lines[0]


def test_fsmc_sim_runs_each_robot_on_physics():
    for path, duration in ((PAPER_ROBOT, '0.3'), (SKID_STEER, '3')):
        out = subprocess.run([sys.executable, '-m', 'fsmc_ros.cli', 'sim', '--config', path,
                              '--duration', duration, '--json'], capture_output=True,
                             text=True, timeout=120)
        assert out.returncode == 0, out.stderr
        run = json.loads(out.stdout)
        assert run['plant_model'] == 'mujoco'
        assert run['final_true_position_error'] is not None


def test_the_same_config_gives_the_same_floats():
    config = load_config(SKID_STEER, {'scenario.duration': 2.0})
    a, b = simulate(config), simulate(config)
    for name in ('x', 'y', 'theta', 'v_c', 'omega_c'):
        np.testing.assert_array_equal(a[name], b[name])


def test_a_physics_study_draws_the_world_and_runs_every_law(tmp_path):
    from fsmc_ros.studies.physics_study import draw_physics, PhysicsRanges, run_physics_study
    base = load_config(SKID_STEER)
    result = run_physics_study(runs=2, seed=3, duration=3.0, laws=['offset_ism', 'coupled'],
                               config=base, trajectory='circle', jobs=1, progress=False,
                               physics_errors=True)
    assert set(result.metrics) == {'offset_ism', 'coupled'}
    assert all(len(rows) == 2 for rows in result.metrics.values())
    friction = result.samples.columns['physics_friction']
    lo, hi = PhysicsRanges().friction
    assert np.all((friction >= lo) & (friction <= hi))
    # the draws depend on the seed alone, and are the runs' worlds
    np.testing.assert_array_equal(draw_physics(2, 3, base)['physics.friction'], friction)
    laws = result.metrics
    assert laws['offset_ism'][0] != laws['offset_ism'][1]   # two different worlds
    assert result.settings['plant_model'] == 'mujoco'


def test_study_base_errors_physics_needs_a_mujoco_config():
    out = subprocess.run([sys.executable, '-m', 'fsmc_ros.cli', 'study', '--runs', '1',
                          '--base-errors', 'physics', '--config',
                          os.path.join(HERE, '..', 'config', 'real_base.yaml')],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert out.stderr.strip().startswith('fsmc: error: --base-errors physics: needs a MuJoCo')


def test_max_slope_bounds_the_drawn_slope_and_is_refused_without_physics(capsys):
    from fsmc_ros.cli import main
    from fsmc_ros.commands.study import _physics_ranges
    from fsmc_ros.studies.physics_study import draw_physics
    assert main(['study', '--runs', '1', '--max-slope', '0.1']) == 2
    assert capsys.readouterr().err.strip() == (
        'fsmc: error: --max-slope: only with --base-errors physics')
    assert main(['study', '--runs', '1', '--base-errors', 'physics', '--config',
                 'mujoco_skid_steer.yaml', '--max-slope', '-1']) == 2
    assert '--max-slope -1: expected 0 to 0.5 rad' in capsys.readouterr().err
    base = load_config('mujoco_skid_steer.yaml')
    flat = _physics_ranges(argparse.Namespace(max_slope=0.0))
    slopes = draw_physics(20, 0, base, flat)['physics.slope']
    assert np.all(slopes == 0.0)
    assert np.any(draw_physics(20, 0, base)['physics.slope'] > 0.01)


def test_the_physics_benchmark_reports_each_robot_and_the_engines_share():
    from fsmc_ros.bench.physics import bench_physics_sim, ROBOTS
    figures = bench_physics_sim(duration=0.5, repeats=1)
    for name in ROBOTS:
        assert figures[f'physics_sim_realtime_factor_{name}'] > 0.0
        # the engine alone cannot take longer than the run that contains it (timer noise)
        assert 0.0 < figures[f'physics_mj_step_share_{name}'] < 1.2
        assert figures[f'physics_hz_{name}'] >= 500.0


def test_fsmc_tune_on_physics_says_how_to_tune_a_physics_robot():
    out = subprocess.run([sys.executable, '-m', 'fsmc_ros.cli', 'tune', '--config', SKID_STEER],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    line = out.stderr.strip()
    assert line.startswith('fsmc: error: fsmc tune searches on the package') and '\n' not in line
    assert 'fsmc identify' in line and 'calibrate' in line
