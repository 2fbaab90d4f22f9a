"""The velocity base (plant.model: velocity) as a node graph: lockstep equals fsmc sim."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip('rclpy')

from fsmc_ros.core.config import flatten, load_config  # noqa: E402
from fsmc_ros.commands.report import RUN_LABELS  # noqa: E402
from fsmc_ros.core.simulation import build_trajectory, simulate  # noqa: E402

REAL_BASE = os.path.join(os.path.dirname(__file__), '..', 'config', 'real_base.yaml')
SKID_BASE = os.path.join(os.path.dirname(__file__), '..', 'config', 'skid_base.yaml')
SCENARIO_KEYS = RUN_LABELS
LOCKSTEP_DOMAIN = 47
CLI_DOMAIN = 48
NODES_DOMAIN = 49

pytestmark = pytest.mark.graph


def _env(domain):
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    return env


def _fsmc(*args, domain=CLI_DOMAIN, timeout=300):
    out = subprocess.run([sys.executable, '-m', 'fsmc_ros.cli', *args], capture_output=True,
                         text=True, timeout=timeout, env=_env(domain))
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout), out.stderr


def _assert_same_metrics(got, expected, scenario=True):
    """Every metric of ``expected`` (fsmc sim --json) to 1e-9, the scenario labels equal."""
    for key, value in expected.items():
        if key in SCENARIO_KEYS or key == 'bag':
            if scenario and key != 'bag':
                assert got[key] == value, key
            continue
        if isinstance(value, float) and got[key] is not None:
            assert math.isclose(got[key], value, rel_tol=0, abs_tol=1e-9), (key, got[key],
                                                                            value)
        else:
            assert got[key] == value, (key, got[key], value)


def test_lockstep_velocity_graph_equals_offline_simulation():
    from fsmc_ros.graph import run_graph
    config = load_config(REAL_BASE, {'scenario.duration': 2.0})
    assert config.plant.model == 'velocity' and config.scenario.dt == 0.02
    result = run_graph(config, 'lockstep', domain_id=LOCKSTEP_DOMAIN)
    offline = simulate(config)
    # three nodes: the base takes /cmd_vel itself
    assert set(result.exit_codes) == {'trajectory_generator', 'kinematic_controller',
                                      'simulated_plant'}
    assert all(code == 0 for code in result.exit_codes.values()), result.exit_codes
    assert len(result.series['t']) == len(offline['t']) == 101
    np.testing.assert_allclose(result.series['t'], offline['t'], rtol=0, atol=1e-12)
    for name in ('x', 'y', 'v', 'omega', 'x_e', 'y_e', 'theta_e', 'g_hat', 'v_c', 'omega_c',
                 'x_true', 'y_true', 'x_r', 'y_r'):
        np.testing.assert_allclose(result.series[name], offline[name], rtol=0, atol=1e-9,
                                   err_msg=name)
    for name in ('theta', 'theta_true'):
        d = np.angle(np.exp(1j * (result.series[name] - offline[name])))
        assert np.max(np.abs(d)) < 1e-9, name
    # the encoder odometry drifts from the truth: they are different signals
    assert np.max(np.abs(offline['x'] - offline['x_true'])) > 0.0
    assert 'tau_r' not in result.series
    expected = offline.metrics()
    assert expected['final_true_position_error'] is not None
    for key, value in expected.items():
        if isinstance(value, float):
            assert result.metrics[key] == pytest.approx(value, abs=1e-9), key
        else:
            assert result.metrics[key] == value, key
    assert result.metrics['max_abs_tau'] is None and result.metrics['control_effort'] is None


def test_lockstep_skid_base_with_every_base_class_equals_offline_simulation():
    # skid_base: offset_ism, v_gain, omega_gain, icr_offset, stiction, bias, truth odometry
    from fsmc_ros.graph import run_graph
    config = load_config(SKID_BASE, {'scenario.duration': 2.0, 'base.v_bias': 0.01})
    assert config.kinematic.law == 'offset_ism' and config.base.odometry == 'truth'
    result = run_graph(config, 'lockstep', domain_id=LOCKSTEP_DOMAIN)
    offline = simulate(config)
    assert all(code == 0 for code in result.exit_codes.values()), result.exit_codes
    assert len(result.series['t']) == len(offline['t']) == 101
    for name in ('x', 'y', 'v', 'omega', 'x_e', 'y_e', 'theta_e', 'g_hat', 'v_c', 'omega_c',
                 'd_v_hat', 'd_omega_hat', 'psi_hat', 'x_true', 'y_true'):
        np.testing.assert_allclose(result.series[name], offline[name], rtol=0, atol=1e-9,
                                   err_msg=name)
    assert np.max(np.abs(offline['d_omega_hat'])) > 0.0  # the integral acted
    expected = offline.metrics()
    for key, value in expected.items():
        if isinstance(value, float):
            assert result.metrics[key] == pytest.approx(value, abs=1e-9), key
        else:
            assert result.metrics[key] == value, key


def test_bringup_record_and_analyze_of_the_velocity_base_equal_fsmc_sim(tmp_path):
    from fsmc_ros.bag import BagReader
    bag = tmp_path / 'rec'
    scenario = ['--config', REAL_BASE, '--duration', '1']
    bringup, _ = _fsmc('bringup', '--mode', 'lockstep', *scenario, '--record', str(bag),
                       '--json')
    simulated, _ = _fsmc('sim', *scenario, '--json')
    assert simulated['plant_model'] == 'velocity'
    assert bringup['mode'] == 'lockstep'
    assert set(bringup) - {'mode', 'bag'} == set(simulated)
    _assert_same_metrics(bringup, simulated)
    plant = ('/odom', '/simulated_plant/ground_truth', '/joint_states', '/clock')
    controller = ('/cmd_vel', '/kinematic_controller/state')
    with BagReader(bag) as reader:
        counts = {name: info.count for name, info in reader.topics.items()}
        payloads: dict = {topic: [] for topic in plant + controller}
        for topic, _, data, _, _ in reader.messages(list(payloads)):
            payloads[topic].append(data)
    # every step once: 51 different messages of each (t_0 .. t_1 at 50 Hz); a step whose
    # answer came late (a loaded machine) was sent again whole by the plant (its lockstep
    # re-send), byte for byte, and the recorder kept both: the same number of repeats on
    # each of the plant's topics, at most that many answers again from the controller
    repeats = {t: len(p) - len(set(p)) for t, p in payloads.items()}
    for topic, data in payloads.items():
        assert len(set(data)) == 51 and counts[topic] == len(data), (topic, counts)
    assert len({repeats[t] for t in plant}) == 1, repeats
    assert all(repeats[t] <= repeats['/odom'] for t in controller), repeats
    assert '/wheel_torques' not in counts and '/dynamic_controller/state' not in counts
    analyzed, _ = _fsmc('analyze', str(bag), '--config', REAL_BASE, '--json')
    _assert_same_metrics(analyzed, simulated, scenario=False)
    assert set(analyzed) == set(simulated) - set(SCENARIO_KEYS)


def test_sim_out_of_a_velocity_base_analyzes_to_the_same_metrics(tmp_path):
    from fsmc_ros.bag import BagReader
    bag = tmp_path / 'sim'
    simulated, _ = _fsmc('sim', '--config', REAL_BASE, '--duration', '1', '--trajectory',
                         'sine', '--out', str(bag), '--json')
    assert simulated['final_true_position_error'] is not None
    assert simulated['max_abs_tau'] is None
    with BagReader(bag) as reader:
        topics = set(reader.topics)
    assert '/simulated_plant/ground_truth' in topics
    assert '/wheel_torques' not in topics and '/dynamic_controller/state' not in topics
    analyzed, _ = _fsmc('analyze', str(bag), '--config', REAL_BASE, '--json')
    _assert_same_metrics(analyzed, simulated, scenario=False)


def test_the_velocity_graph_has_no_dynamic_controller_and_waits_for_its_own_readers():
    from fsmc_ros.graph import plan
    config = load_config(REAL_BASE)
    assert plan.graph_nodes(config) == ('trajectory_generator', 'kinematic_controller',
                                        'simulated_plant')
    assert 'dynamic_controller' in plan.graph_nodes(load_config(None))
    need = plan.expected_subscribers('lockstep', True, 'velocity')
    assert all(owner != 'dynamic_controller' for owner, _ in need)
    assert need[('simulated_plant', '/odom')] == 4   # generator, controller, bringup, recorder
    assert need[('simulated_plant', '/clock')] == 2     # the recorder x2 (the others: /odom)
    # a lockstep step: /odom to 3 readers, /reference, /cmd_vel, the state, the ground truth
    assert plan.lockstep_deliveries(config) == 7
    assert need[('kinematic_controller', '/cmd_vel')] == 2   # the plant, the recorder
    assert '/wheel_torques' not in plan.per_step_topics(config)
    assert '/simulated_plant/ground_truth' in plan.per_step_topics(config)


class _Nodes:
    """In-process nodes in one rclpy context (no traffic needed: configure-time checks)."""

    def __init__(self):
        import rclpy
        from rclpy.context import Context
        from rclpy.signals import SignalHandlerOptions
        from fsmc_ros.nodes.process import keep_discovery_local
        keep_discovery_local()
        self.rclpy = rclpy
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=NODES_DOMAIN,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.nodes = []

    def add(self, node_class, config, **local):
        from rclpy.parameter import Parameter
        flat = flatten(config)
        params = [Parameter(k, value=list(v) if isinstance(v, tuple) else v)
                  for k, v in flat.items()]
        params += [Parameter(k, value=v) for k, v in local.items()]
        node = node_class(context=self.ctx, parameter_overrides=params)
        self.nodes.append(node)
        return node

    def close(self):
        for node in self.nodes:
            node.destroy_node()
        self.rclpy.try_shutdown(context=self.ctx)


@pytest.fixture
def nodes():
    n = _Nodes()
    yield n
    n.close()


def test_kinematic_controller_warns_of_a_gain_past_its_discrete_bound(nodes):
    from diagnostic_msgs.msg import DiagnosticStatus
    from fsmc_ros.core.discrete import stability_warnings
    from fsmc_ros.nodes.kinematic_controller import KinematicControllerNode
    # the paper's gains at 20 ms: (alpha + beta) dt = 100 x 0.02 = 2, at the d = 0 bound 2
    unstable = load_config(None, {'scenario.dt': 0.02, 'kinematic.law': 'coupled'})
    node = nodes.add(KinematicControllerNode, unstable)
    lines = [w for w in stability_warnings(unstable, 0.0) if not w.startswith('dynamic.')]
    assert lines and any('kinematic.alpha + beta' in w for w in lines)
    assert node.stability == lines
    level, message, _ = node.diagnostic_status(node.now_ns())
    assert level == DiagnosticStatus.WARN
    assert 'kinematic.alpha + beta' in message and 'dynamic.' not in message
    # the velocity base's gains at its 50 Hz with its delay and lag: nothing to say
    node = nodes.add(KinematicControllerNode, load_config(REAL_BASE),
                     node_name='kinematic_controller_ok')
    assert node.stability == []
    assert 'discrete stability' not in node.diagnostic_status(node.now_ns())[1]


def test_trajectory_generator_re_times_as_fsmc_sim_and_says_so(nodes):
    from diagnostic_msgs.msg import DiagnosticStatus
    from fsmc_ros.nodes.trajectory_generator import TrajectoryGeneratorNode
    # the sine at v_r 0.3 is faster than the base allows at the 0.8 margin: re-timed
    config = load_config(REAL_BASE, {'scenario.trajectory': 'sine'})
    traj, scale = build_trajectory(config)
    assert scale.scale > 1.0
    node = nodes.add(TrajectoryGeneratorNode, config)
    assert node.time_scale == scale
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message
    for t in (0.0, 1.3, 7.7):
        got = deserialize_message(node._reference(0, t), Odometry)  # the bytes it publishes
        ref = traj.evaluate(t)
        assert got.pose.pose.position.x == pytest.approx(float(ref.x_r), abs=1e-12)
        assert got.twist.twist.linear.x == pytest.approx(float(ref.v_r), abs=1e-12)
    level, message, values = node.diagnostic_status(node.now_ns())
    assert level == DiagnosticStatus.WARN
    assert f'{scale.scale:.3g}x slower' in message
    assert {kv.key: kv.value for kv in values}['time scale'] == f'{scale.scale:.6g}'
    # a forced scale is said, as OK; none needed: nothing said
    forced = nodes.add(TrajectoryGeneratorNode, load_config(
        REAL_BASE, {'scenario.time_scale': 2.0}), node_name='generator_forced')
    level, message, _ = forced.diagnostic_status(forced.now_ns())
    assert forced.time_scale.scale == 2.0 and level == DiagnosticStatus.OK
    assert 'scenario.time_scale = 2' in message
    plain = nodes.add(TrajectoryGeneratorNode, load_config(REAL_BASE),
                      node_name='generator_plain')
    assert plain.time_scale.scale == 1.0 and plain.retiming == ''
