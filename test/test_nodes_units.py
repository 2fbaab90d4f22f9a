"""Each node alone over localhost DDS, fed by a probe node: outputs equal the core's."""

import math
import os

import pytest

rclpy = pytest.importorskip('rclpy')

from fsmc_ros.core.config import load_config  # noqa: E402
from fsmc_ros.core.disturbance import Disturbance  # noqa: E402
from fsmc_ros.core.dynamic import DynamicController  # noqa: E402
from fsmc_ros.core.kinematic import KinematicController  # noqa: E402
from fsmc_ros.core.plant import Plant  # noqa: E402
from fsmc_ros.core.trajectory import trajectory_from_scenario  # noqa: E402
from fsmc_ros.nodes.messages import (array_fields, array_stamp_ns, make_array,  # noqa: E402
                                     make_odometry, ns_to_stamp, odometry_to_floats,
                                     quaternion_to_yaw, seconds_to_ns, stamp_to_ns,
                                     yaw_to_quaternion)
from fsmc_ros.nodes.process import keep_discovery_local  # noqa: E402
from fsmc_ros.nodes.qos import DATA_QOS, LATCHED_QOS, STATE_QOS  # noqa: E402

pytestmark = pytest.mark.graph

DOMAIN_ID = 150
TIMEOUT = 10.0  # [s] bound of every wait


class Graph:
    """One rclpy context with an executor, a probe node and the nodes under test."""

    def __init__(self, domain_id: int) -> None:
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        keep_discovery_local()
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.ex = SingleThreadedExecutor(context=self.ctx)
        self.probe = rclpy.create_node('probe', context=self.ctx)
        self.ex.add_node(self.probe)
        self.nodes = []

    def add(self, node_class, **params):
        from rclpy.parameter import Parameter
        node = node_class(context=self.ctx, parameter_overrides=[
            Parameter(k, value=v) for k, v in params.items()])
        self.ex.add_node(node)
        self.nodes.append(node)
        return node

    def publisher(self, msg_type, topic, qos=DATA_QOS):
        return self.probe.create_publisher(msg_type, topic, qos)

    def collect(self, msg_type, topic, qos=DATA_QOS):
        got = []
        self.probe.create_subscription(msg_type, topic, got.append, qos)
        return got

    def spin_until(self, predicate, timeout: float = TIMEOUT) -> bool:
        import time
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.ex.spin_once(timeout_sec=0.01)
        return True

    def spin_for(self, seconds: float) -> None:
        import time
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.ex.spin_once(timeout_sec=0.01)

    def connected(self, pub, n: int = 1) -> bool:
        return self.spin_until(lambda: pub.get_subscription_count() >= n)

    def close(self) -> None:
        self.ex.shutdown(timeout_sec=1.0)
        for node in self.nodes:
            node.destroy_node()
        self.probe.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


@pytest.fixture(scope='module')
def graph():
    g = Graph(DOMAIN_ID + int(os.environ.get('FSMC_TEST_DOMAIN_OFFSET', '0')))
    yield g
    g.close()


def odom(stamp_ns, x, y, theta, v, omega):
    return make_odometry(stamp_ns, 'odom', 'base_link', x, y, theta, v, omega)


def test_kinematic_controller_equals_core(graph):
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Float64MultiArray
    from fsmc_ros.nodes.kinematic_controller import KinematicControllerNode
    graph.add(KinematicControllerNode, mode='lockstep',
              **{'limits.v_max': 3.0, 'kinematic.k': 20.0})
    odom_pub = graph.publisher(Odometry, '/odom')
    ref_pub = graph.publisher(Odometry, '/reference')
    cmds = graph.collect(TwistStamped, '/cmd_vel')
    states = graph.collect(Float64MultiArray, '/kinematic_controller/state',
                           STATE_QOS)
    assert graph.connected(odom_pub) and graph.connected(ref_pub)
    assert graph.spin_until(lambda: graph.probe.count_publishers('/cmd_vel') >= 1)
    config = load_config(None, {'limits.v_max': 3.0, 'kinematic.k': 20.0})
    core = KinematicController(config.kinematic, config.fuzzy, config.limits, config.robot)
    traj = trajectory_from_scenario(config.scenario)
    dt_ns = 10_000_000
    for k in range(20):
        stamp = k * dt_ns
        t = stamp / 1e9
        ref = traj.evaluate(t)
        pose = (0.9 + 0.01 * k, -0.2 + 0.02 * k, 0.3 - 0.01 * k, 0.1 * k, 0.05 * k)
        ref_pub.publish(odom(stamp, ref.x_r, ref.y_r, ref.theta_r, ref.v_r, ref.omega_r))
        odom_pub.publish(odom(stamp, *pose))
        assert graph.spin_until(lambda: len(cmds) > k and len(states) > k), k
        # what the node saw after the quaternion round trip
        theta = quaternion_to_yaw(*yaw_to_quaternion(pose[2]))
        theta_r = quaternion_to_yaw(*yaw_to_quaternion(ref.theta_r))
        out = core.step(t, dt_ns / 1e9 if k else config.scenario.dt, pose[0], pose[1], theta,
                        pose[3], pose[4], ref.x_r, ref.y_r, theta_r, ref.v_r, ref.omega_r)
        cmd = cmds[k]
        assert stamp_to_ns(cmd.header.stamp) == stamp
        assert cmd.twist.linear.x == out.v_c and cmd.twist.angular.z == out.omega_c
        assert list(states[k].data) == [out.x_e, out.y_e, out.theta_e, out.s1, out.s2,
                                        out.s2_dot, out.g, out.g_hat, out.v_c, out.omega_c,
                                        out.d_v_hat, out.d_omega_hat, out.psi_hat]
        assert array_stamp_ns(states[k]) == stamp
        assert array_fields(states[k])[0] == 'x_e'
    # limits.v_max is applied by the node (through the core limiter) and was active
    assert max(abs(c.twist.linear.x) for c in cmds) == pytest.approx(3.0, abs=1e-9)


def test_dynamic_controller_equals_core(graph):
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Float64MultiArray
    from fsmc_ros.nodes.dynamic_controller import DynamicControllerNode
    graph.add(DynamicControllerNode, mode='realtime', cmd_vel_timeout=0.0, odom_timeout=0.0,
              **{'dynamic.tau_max': 5.0})
    cmd_pub = graph.publisher(TwistStamped, '/cmd_vel')
    odom_pub = graph.publisher(Odometry, '/odom')
    torques = graph.collect(Float64MultiArray, '/wheel_torques')
    states = graph.collect(Float64MultiArray, '/dynamic_controller/state', STATE_QOS)
    assert graph.connected(cmd_pub) and graph.connected(odom_pub)
    config = load_config(None, {'dynamic.tau_max': 5.0})
    core = DynamicController(config.dynamic, config.robot)
    dt_ns = 5_000_000
    base = 1_000_000_000
    for k in range(20):
        stamp = base + k * dt_ns
        v, w = 0.1 * k, -0.05 * k
        odom_pub.publish(odom(stamp, 0.0, 0.0, 0.0, v, w))
        assert graph.spin_until(
            lambda: graph.nodes[-1].odom is not None and graph.nodes[-1].odom[0] == stamp)
        cmd = TwistStamped()
        cmd.header.stamp = ns_to_stamp(stamp)
        cmd.twist.linear.x = 1.0 + 0.3 * math.sin(k)
        cmd.twist.angular.z = 0.5 * math.cos(k)
        cmd_pub.publish(cmd)
        assert graph.spin_until(lambda: len(torques) > k and len(states) > k), k
        out = core.step(stamp / 1e9, dt_ns / 1e9 if k else config.scenario.dt,
                        cmd.twist.linear.x, cmd.twist.angular.z, v, w)
        assert list(torques[k].data) == [out.tau_r, out.tau_l]
        assert array_stamp_ns(torques[k]) == stamp
        assert list(states[k].data) == [out.s3, out.s4, out.v_c_dot, out.omega_c_dot,
                                        out.tau_r, out.tau_l]
    assert max(abs(t.data[0]) for t in torques) <= 5.0 + 1e-12


def test_lockstep_nodes_follow_the_odom_stamps_without_a_clock_reader(graph):
    """In lockstep the generator and both controllers take their sim time from /odom."""
    from nav_msgs.msg import Odometry
    from rclpy.parameter import Parameter
    from fsmc_ros.nodes.dynamic_controller import DynamicControllerNode
    from fsmc_ros.nodes.kinematic_controller import KinematicControllerNode
    from fsmc_ros.nodes.trajectory_generator import TrajectoryGeneratorNode
    nodes = []
    for cls in (KinematicControllerNode, DynamicControllerNode, TrajectoryGeneratorNode):
        node = cls(context=graph.ctx, namespace='/sim_time', parameter_overrides=[
            Parameter('mode', value='lockstep'), Parameter('use_sim_time', value=True),
            Parameter('scenario.dt', value=0.005)])
        graph.ex.add_node(node)
        graph.nodes.append(node)
        nodes.append(node)
    assert all('/clock' not in [s.topic_name for s in n.subscriptions] for n in nodes)
    refs = graph.collect(Odometry, '/sim_time/reference')
    odom_pub = graph.publisher(Odometry, '/sim_time/odom')
    assert graph.connected(odom_pub, 3)
    assert graph.spin_until(lambda: graph.probe.count_publishers('/sim_time/reference') >= 1)
    for stamp in (0, 5_000_000, 10_000_000):
        odom_pub.publish(odom(stamp, 0.1, 0.0, 0.0, 0.0, 0.0))
        assert graph.spin_until(lambda: all(n.now_ns() == stamp for n in nodes)), stamp
    # the generator's ticks are the stamps of /odom: each reference, and the next one ahead
    assert graph.spin_until(lambda: len(refs) >= 4)
    assert sorted(stamp_to_ns(r.header.stamp) for r in refs) == [0, 5_000_000, 10_000_000,
                                                                 15_000_000]
    # an older /odom does not turn the nodes' time back, nor is it the generator's pose
    odom_pub.publish(odom(5_000_000, 0.7, 0.0, 0.0, 0.0, 0.0))
    graph.spin_for(0.2)
    assert all(n.now_ns() == 10_000_000 for n in nodes)
    assert nodes[2].robot_pose[0] == 0.1


def test_plant_equals_core_in_lockstep(graph):
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from fsmc_ros.nodes.simulated_plant import SimulatedPlantNode
    overrides = {'scenario.dt': 0.01, 'scenario.duration': 4.3, 'disturbance.dv.start': 0.0}
    graph.add(SimulatedPlantNode, mode='lockstep', start_time=-1.0, **overrides)
    plant_node = graph.nodes[-1]
    torque_pub = graph.publisher(Float64MultiArray, '/wheel_torques')
    odoms = graph.collect(Odometry, '/odom')
    clocks = graph.collect(Clock, '/clock')
    joints = graph.collect(JointState, '/joint_states')
    dists = graph.collect(Float64MultiArray, '/disturbance')
    assert graph.connected(torque_pub)
    assert graph.spin_until(lambda: graph.probe.count_publishers('/odom') >= 1)
    plant_node.set_parameters([rclpy.parameter.Parameter('start_time', value=0.0)])
    config = load_config(None, overrides)
    core = Plant(config.robot, config.plant, Disturbance(config.disturbance))
    traj = trajectory_from_scenario(config.scenario)
    core.reset(*traj.initial_pose(config.scenario.initial_error))
    for k in range(10):
        stamp = seconds_to_ns(k * 0.01)
        assert graph.spin_until(lambda: any(stamp_to_ns(o.header.stamp) == stamp
                                            for o in odoms)), k
        o = [o for o in odoms if stamp_to_ns(o.header.stamp) == stamp][-1]
        x, y, theta, v, w, phi_r, phi_l = core.state
        assert odometry_to_floats(o)[:2] == (x, y)
        assert odometry_to_floats(o)[3:] == (v, w)
        assert abs(odometry_to_floats(o)[2] - theta) < 1e-15
        assert o.header.frame_id == 'odom' and o.child_frame_id == 'base_link'
        assert graph.spin_until(lambda: any(stamp_to_ns(c.clock) == stamp
                                            for c in clocks))
        tau = (0.3 * math.sin(k), -0.2 + 0.01 * k)
        torque_pub.publish(make_array(('tau_r', 'tau_l'), tau, stamp))
        core.step(k * 0.01, 0.01, *tau)
    assert graph.spin_until(lambda: len(joints) >= 11 and len(dists) >= 11)
    j = joints[10]  # the state after ten steps (no re-send: torques came in time)
    assert list(j.name) == ['right_wheel_joint', 'left_wheel_joint']
    assert stamp_to_ns(j.header.stamp) == seconds_to_ns(0.1)
    assert list(j.position) == list(core.state[5:7])
    assert list(j.velocity) == list(core.wheel_speeds())
    assert array_fields(dists[10]) == ['dv', 'domega', 'r_v', 'r_omega']
    d = dists[10]
    t = array_stamp_ns(d) / 1e9
    assert list(d.data) == list(Disturbance(config.disturbance)(t))
    assert d.data[0] != 0.0  # dv is active from t = 0 here


def test_trajectory_generator_realtime_and_path(graph):
    from nav_msgs.msg import Odometry, Path
    from fsmc_ros.nodes.trajectory_generator import TrajectoryGeneratorNode
    refs = graph.collect(Odometry, '/reference')
    paths = graph.collect(Path, '/reference_path', LATCHED_QOS)
    graph.add(TrajectoryGeneratorNode, mode='realtime', rate=100.0, **{
        'scenario.trajectory': 'sine', 'scenario.reference': 'consistent'})
    node = graph.nodes[-1]
    assert graph.spin_until(lambda: len(refs) >= 20 and len(paths) >= 1)
    config = load_config(None, {'scenario.trajectory': 'sine',
                                'scenario.reference': 'consistent'})
    traj = trajectory_from_scenario(config.scenario)
    for msg in refs[-5:]:
        t = (stamp_to_ns(msg.header.stamp) - node.start_ns) / 1e9
        ref = traj.evaluate(t)
        x, y, theta, v, w = odometry_to_floats(msg)
        assert (x, y, v, w) == (ref.x_r, ref.y_r, ref.v_r, ref.omega_r)
        assert abs(math.remainder(theta - ref.theta_r, 2 * math.pi)) < 1e-12
    path = paths[-1]
    assert path.header.frame_id == 'odom'
    assert len(path.poses) == round(config.scenario.duration / 0.02) + 1
    assert path.poses[10].pose.position.y == traj.evaluate(10 * 0.02).y_r


def test_parameters_validated_on_set_and_applied_post_set(graph):
    """Jazzy's idiom: the on-set callback only validates; configure() runs once values are set."""
    from rclpy.parameter import Parameter
    from fsmc_ros.nodes.dynamic_controller import DynamicControllerNode
    node = graph.add(DynamicControllerNode, node_name='dyn_post_set')
    seen = []
    original = node.configure

    def spy(config, values, initial):
        # in the post-set callback the parameter already holds its new value
        seen.append((node.get_parameter('dynamic.mu_v').value, config.dynamic.mu_v, initial))
        original(config, values, initial)

    node.configure = spy
    result = node.set_parameters([Parameter('dynamic.mu_v', value=12.5)])[0]
    assert result.successful
    assert seen == [(12.5, 12.5, False)]
    assert node.controller.params.mu_v == 12.5 and node.config.dynamic.mu_v == 12.5
    # a refused change never reaches configure() and changes nothing
    refused = node.set_parameters([Parameter('dynamic.mu_v', value=-1.0)])[0]
    assert not refused.successful and 'mu_v' in refused.reason
    assert seen == [(12.5, 12.5, False)]
    assert node.get_parameter('dynamic.mu_v').value == 12.5
    assert node.controller.params.mu_v == 12.5


def test_nodes_take_their_defaults_from_the_parameter_classes(graph, monkeypatch):
    """One source of defaults: a node never re-reads config/paper.yaml."""
    from fsmc_ros.core import config as config_module
    from fsmc_ros.nodes.trajectory_generator import TrajectoryGeneratorNode

    def no_file(*args, **kwargs):
        raise AssertionError('a node read a parameter file')

    monkeypatch.setattr(config_module, 'load_config', no_file)
    monkeypatch.setattr(config_module, 'find_config', no_file)
    node = graph.add(TrajectoryGeneratorNode, node_name='gen_defaults')
    from fsmc_ros.core.params import Config
    assert node.config == Config()


def _lifecycle_call(graph, client, request):
    assert client.wait_for_service(timeout_sec=TIMEOUT)
    future = client.call_async(request)
    assert graph.spin_until(future.done)
    return future.result()


def test_kinematic_controller_lifecycle_through_its_services(graph):
    """configure / activate / deactivate / cleanup over lifecycle_msgs services."""
    from geometry_msgs.msg import TwistStamped
    from lifecycle_msgs.msg import State, Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    from nav_msgs.msg import Odometry
    from rclpy.parameter import Parameter
    from fsmc_ros.nodes.kinematic_controller import KinematicControllerNode
    node = KinematicControllerNode(
        context=graph.ctx, namespace='/lifecycle_test', parameter_overrides=[
            Parameter('autostart', value=False), Parameter('mode', value='lockstep')])
    graph.ex.add_node(node)
    graph.nodes.append(node)
    base = '/lifecycle_test/kinematic_controller'
    get_state = graph.probe.create_client(GetState, f'{base}/get_state')
    change = graph.probe.create_client(ChangeState, f'{base}/change_state')
    odom_pub = graph.publisher(Odometry, '/lifecycle_test/odom')
    ref_pub = graph.publisher(Odometry, '/lifecycle_test/reference')
    cmds = graph.collect(TwistStamped, '/lifecycle_test/cmd_vel')
    assert graph.connected(odom_pub) and graph.connected(ref_pub)
    assert graph.spin_until(lambda: graph.probe.count_publishers('/lifecycle_test/cmd_vel'))

    def state():
        return _lifecycle_call(graph, get_state, GetState.Request()).current_state.id

    def transition(tid):
        return _lifecycle_call(graph, change, ChangeState.Request(
            transition=Transition(id=tid))).success

    stamp = [0]

    def send_pair():
        stamp[0] += 10_000_000
        ref_pub.publish(odom(stamp[0], 1.0, 0.5, 0.2, 1.0, 0.5))
        odom_pub.publish(odom(stamp[0], 0.0, 0.0, 0.0, 0.0, 0.0))
        graph.spin_until(lambda: False, 0.3)   # let a command come, if one would

    assert state() == State.PRIMARY_STATE_UNCONFIGURED and node.controller is None
    send_pair()
    assert cmds == []                                    # unconfigured: nothing
    assert transition(Transition.TRANSITION_CONFIGURE)
    assert state() == State.PRIMARY_STATE_INACTIVE and node.controller is not None
    send_pair()
    assert cmds == []                                    # inactive: nothing
    assert transition(Transition.TRANSITION_ACTIVATE)
    assert state() == State.PRIMARY_STATE_ACTIVE
    send_pair()
    assert len(cmds) == 1 and cmds[0].twist.linear.x != 0.0   # active: it commands
    assert transition(Transition.TRANSITION_DEACTIVATE)
    assert graph.spin_until(lambda: len(cmds) == 2)
    assert cmds[1].twist.linear.x == 0.0 and cmds[1].twist.angular.z == 0.0  # zero, once
    send_pair()
    assert len(cmds) == 2                                # inactive again: nothing more
    assert transition(Transition.TRANSITION_CLEANUP)
    assert state() == State.PRIMARY_STATE_UNCONFIGURED and node.controller is None
    # a transition the state machine does not allow from here is refused
    assert not transition(Transition.TRANSITION_ACTIVATE)


def test_controllers_autostart_active(graph):
    from fsmc_ros.nodes.dynamic_controller import DynamicControllerNode
    node = graph.add(DynamicControllerNode, node_name='dyn_autostart')
    assert node.lifecycle_state == 'active' and node.active and node.controller is not None
