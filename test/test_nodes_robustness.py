"""Bad input, stale input, refused parameter changes, and clean exits on SIGINT/SIGTERM."""

import math
import signal
import subprocess
import sys
import time

import pytest

rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from fsmc_ros.nodes.messages import (array_stamp_ns, make_odometry, ns_to_stamp,  # noqa: E402
                                     odometry_to_floats, stamp_to_ns)
from fsmc_ros.nodes.process import localhost_env  # noqa: E402
from fsmc_ros.nodes.qos import DIAGNOSTICS_QOS  # noqa: E402
from test_nodes_units import Graph  # noqa: E402

pytestmark = pytest.mark.graph

NODE_MODULES = ('trajectory_generator', 'kinematic_controller', 'dynamic_controller',
                'simulated_plant')


@pytest.fixture(scope='module')
def graph():
    g = Graph(151)
    yield g
    g.close()


def _remove(graph, node):
    graph.ex.remove_node(node)
    graph.nodes.remove(node)
    node.destroy_node()


@pytest.fixture(autouse=True)
def _only_this_tests_nodes(graph):
    """Remove the nodes a test added, even when it failed, so none leaks into the next."""
    before = list(graph.nodes)
    yield
    for node in [n for n in graph.nodes if n not in before]:
        _remove(graph, node)


def _diag_values(arrays, name):
    """Key/values of the last status of node ``name`` in the collected DiagnosticArrays."""
    for array in reversed(arrays):
        for status in array.status:
            if status.name == name:
                return {kv.key: kv.value for kv in status.values}, status
    return None, None


def _send_each(graph, pub, msgs, monitor):
    """Publish one message at a time (realtime inputs keep only the newest) until counted."""
    for msg in msgs:
        before = sum(monitor.rejected.values()) + monitor.accepted
        pub.publish(msg)
        assert graph.spin_until(
            lambda: sum(monitor.rejected.values()) + monitor.accepted > before)


def _finite_twists(msgs):
    return all(math.isfinite(m.twist.linear.x) and math.isfinite(m.twist.angular.z)
               for m in msgs)


def test_kinematic_controller_bad_and_stale_input(graph):
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from fsmc_ros.nodes.kinematic_controller import KinematicControllerNode
    node = graph.add(KinematicControllerNode, odom_timeout=0.3, reference_timeout=0.3,
                     diagnostic_period=0.1)
    odom_pub = graph.publisher(Odometry, '/odom')
    ref_pub = graph.publisher(Odometry, '/reference')
    cmds = graph.collect(TwistStamped, '/cmd_vel')
    diags = graph.collect(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
    assert graph.connected(odom_pub) and graph.connected(ref_pub)
    now = graph.probe.get_clock().now().nanoseconds
    ref_pub.publish(make_odometry(now, 'odom', 'r', 1.0, 0.0, 0.0, 1.0, 1.0))
    assert graph.spin_until(lambda: node.ref is not None)
    odom_pub.publish(make_odometry(now, 'odom', 'b', 0.5, 0.0, 0.0, 0.0, 0.0))
    assert graph.spin_until(lambda: len(cmds) >= 1)
    good = len(cmds)
    bad = [make_odometry(now + 1000, 'odom', 'b', math.nan, 0.0, 0.0, 0.0, 0.0),
           make_odometry(now + 2000, 'odom', 'b', 0.0, 0.0, 0.0, math.inf, 0.0),
           make_odometry(now - 5_000_000, 'odom', 'b', 0.4, 0.0, 0.0, 0.0, 0.0)]
    zero_q = make_odometry(now + 3000, 'odom', 'b', 0.4, 0.0, 0.0, 0.0, 0.0)
    zero_q.pose.pose.orientation.w = 0.0
    bad.append(zero_q)
    _send_each(graph, odom_pub, bad, node.odom_in)
    _send_each(graph, ref_pub, [make_odometry(now + 10, 'odom', 'r', 1.0, math.nan, 0.0,
                                              1.0, 1.0)], node.ref_in)
    assert graph.spin_until(lambda: node.odom_in.rejected.get('nan_or_inf', 0) >= 3
                            and node.odom_in.rejected.get('out_of_order', 0) >= 1
                            and node.ref_in.rejected.get('nan_or_inf', 0) >= 1)
    assert graph.spin_until(lambda: (_diag_values(diags, 'kinematic_controller')[0] or {})
                            .get('/odom rejected nan_or_inf') == '3')
    values, status = _diag_values(diags, 'kinematic_controller')
    assert values['/odom rejected out_of_order'] == '1'
    assert values['/reference rejected nan_or_inf'] == '1'
    assert status.level >= DiagnosticStatus.WARN
    # no bad message produced a command
    assert len(cmds) == good and _finite_twists(cmds)
    # stale input: a zero command (when: test_the_watchdog_zeroes_the_command_on_the_node_clock)
    assert graph.spin_until(lambda: len(cmds) > good and cmds[-1].twist.linear.x == 0.0,
                            timeout=2.0)
    assert cmds[-1].twist.angular.z == 0.0
    assert graph.spin_until(lambda: (_diag_values(diags, 'kinematic_controller')[0] or {})
                            .get('watchdog') == 'zero command')
    _, status = _diag_values(diags, 'kinematic_controller')
    assert status.level == DiagnosticStatus.ERROR and 'stale' in status.message
    assert _finite_twists(cmds)
    _remove(graph, node)


def _clock_to(graph, clock_pub, node, ns, then=None):
    """Publish /clock = ns, wait for the node's clock to read it, then run the due timers."""
    from rosgraph_msgs.msg import Clock
    msg = Clock()
    msg.clock = ns_to_stamp(ns)
    clock_pub.publish(msg)
    assert graph.spin_until(lambda: node.now_ns() == ns)
    if then is not None:
        then()   # what the test sends at this time
    graph.spin_for(0.03)


def test_the_watchdog_zeroes_the_command_on_the_node_clock(graph):
    """
    Stale input, timed on the node's clock (use_sim_time): zero once the timeout has passed.

    The test steps /clock by 10 ms: with inputs received at 1.0 s and a 0.3 s timeout, no
    zero command up to 1.30 s, and the first one at the first watchdog check after it (a
    0.02 s period: by 1.33 s), stamped with that time; wall-clock pauses of the process
    (a garbage collection on a loaded machine) cannot move it.
    """
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from fsmc_ros.nodes.kinematic_controller import KinematicControllerNode
    node = graph.add(KinematicControllerNode, odom_timeout=0.3, reference_timeout=0.3,
                     watchdog_period=0.02, use_sim_time=True)
    clock_pub = graph.publisher(Clock, '/clock')
    odom_pub = graph.publisher(Odometry, '/odom')
    ref_pub = graph.publisher(Odometry, '/reference')
    cmds = graph.collect(TwistStamped, '/cmd_vel')
    assert graph.connected(clock_pub) and graph.connected(odom_pub) and graph.connected(ref_pub)

    def clock_to(ns):
        _clock_to(graph, clock_pub, node, ns)

    start = 1_000_000_000
    clock_to(start)
    ref_pub.publish(make_odometry(start, 'odom', 'r', 1.0, 0.0, 0.0, 1.0, 1.0))
    assert graph.spin_until(lambda: node.ref is not None)
    odom_pub.publish(make_odometry(start, 'odom', 'b', 0.5, 0.0, 0.0, 0.0, 0.0))
    assert graph.spin_until(lambda: len(cmds) >= 1)
    assert node.odom_in.last_receive_ns == node.ref_in.last_receive_ns == start
    good = len(cmds)
    step = 10_000_000
    for ns in range(start + step, start + 300_000_000 + 1, step):
        clock_to(ns)
        assert len(cmds) == good, (ns, 'a command while the inputs are fresh')
    ns = start + 300_000_000
    while len(cmds) == good and ns < start + 400_000_000:
        ns += step
        clock_to(ns)
    assert len(cmds) > good, 'no zero command 0.1 s past the timeout'
    zero = cmds[good]
    assert zero.twist.linear.x == 0.0 and zero.twist.angular.z == 0.0
    stamp = stamp_to_ns(zero.header.stamp)
    assert start + 300_000_000 < stamp <= start + 330_000_000, stamp - start
    assert node.watchdog_active


def test_the_dynamic_watchdog_brakes_on_the_node_clock(graph):
    """
    /cmd_vel stale, /odom fresh, on the node's clock (use_sim_time, /clock by 10 ms).

    A command at 1.0 s with a 0.25 s timeout: not braking up to 1.25 s, braking by the
    first watchdog check after it (0.02 s period: by 1.28 s), /odom sent at every step.
    """
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from fsmc_ros.nodes.dynamic_controller import DynamicControllerNode
    node = graph.add(DynamicControllerNode, cmd_vel_timeout=0.25, odom_timeout=0.4,
                     watchdog_period=0.02, use_sim_time=True)
    clock_pub = graph.publisher(Clock, '/clock')
    cmd_pub = graph.publisher(TwistStamped, '/cmd_vel')
    odom_pub = graph.publisher(Odometry, '/odom')
    assert graph.connected(clock_pub) and graph.connected(cmd_pub) and graph.connected(odom_pub)

    def clock_to(ns):
        _clock_to(graph, clock_pub, node, ns, lambda: _send_each(
            graph, odom_pub, [make_odometry(ns, 'odom', 'b', 0.0, 0.0, 0.0, 0.2, 0.0)],
            node.odom_in))

    start = 1_000_000_000
    clock_to(start)
    cmd = TwistStamped()
    cmd.header.stamp = ns_to_stamp(start)
    cmd.twist.linear.x = 1.0
    _send_each(graph, cmd_pub, [cmd], node.cmd_in)
    assert node.cmd_in.last_receive_ns == start
    step = 10_000_000
    for ns in range(start + step, start + 250_000_000 + 1, step):
        clock_to(ns)
        assert not node.braking, (ns, 'braking while /cmd_vel is fresh')
    ns = start + 250_000_000
    while not node.braking and ns < start + 350_000_000:
        ns += step
        clock_to(ns)
    assert node.braking, 'not braking 0.1 s past the timeout'
    assert ns <= start + 280_000_000, ns - start


def test_dynamic_controller_brakes_when_cmd_vel_stale_zero_torque_when_odom_stale(graph):
    from geometry_msgs.msg import TwistStamped
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Float64MultiArray
    from fsmc_ros.core.dynamic import DynamicController
    from fsmc_ros.nodes.dynamic_controller import DynamicControllerNode
    node = graph.add(DynamicControllerNode, cmd_vel_timeout=0.25, odom_timeout=0.4,
                     diagnostic_period=0.05)
    cmd_pub = graph.publisher(TwistStamped, '/cmd_vel')
    odom_pub = graph.publisher(Odometry, '/odom')
    torques = graph.collect(Float64MultiArray, '/wheel_torques')
    diags = graph.collect(DiagnosticArray, '/diagnostics')
    assert graph.connected(cmd_pub) and graph.connected(odom_pub)
    now = graph.probe.get_clock().now().nanoseconds
    v_meas = 0.2
    odom_pub.publish(make_odometry(now, 'odom', 'b', 0.0, 0.0, 0.0, v_meas, 0.0))
    assert graph.spin_until(lambda: node.odom is not None)
    cmd = TwistStamped()
    cmd.header.stamp = ns_to_stamp(now)
    cmd.twist.linear.x = 1.0
    cmd_pub.publish(cmd)
    assert graph.spin_until(lambda: len(torques) >= 1)
    assert torques[0].data[0] > 0.0   # accelerating towards 1 m/s
    nan_cmd = TwistStamped()
    nan_cmd.header.stamp = ns_to_stamp(now + 1000)
    nan_cmd.twist.linear.x = math.nan
    _send_each(graph, cmd_pub, [nan_cmd], node.cmd_in)
    assert node.cmd_in.rejected.get('nan_or_inf') == 1
    # /cmd_vel stale, /odom fresh: the law with V_c = (0, 0), V_c' = 0 -> braking torques
    expected = DynamicController(node.config.dynamic, node.config.robot).step(
        0.0, node.config.scenario.dt, 0.0, 0.0, v_meas, 0.0)
    assert expected.tau_r < 0.0 and expected.tau_l < 0.0
    n_before = len(torques)
    # (when: test_the_dynamic_watchdog_brakes_on_the_node_clock)
    assert graph.spin_until(lambda: node.braking and len(torques) > n_before, timeout=2.0)
    brake = list(torques[-1].data)
    assert brake == pytest.approx([expected.tau_r, expected.tau_l], rel=1e-12, abs=1e-12)
    # it keeps braking on every new /odom, never holding the last command's torques
    for i in range(1, 4):
        stamp = now + i * 10_000_000
        count = len(torques)
        odom_pub.publish(make_odometry(stamp, 'odom', 'b', 0.0, 0.0, 0.0, v_meas, 0.0))
        assert graph.spin_until(lambda: len(torques) > count)
        assert torques[-1].data[0] < 0.0 and torques[-1].data[1] < 0.0
        assert array_stamp_ns(torques[-1]) == stamp
    assert graph.spin_until(lambda: (_diag_values(diags, 'dynamic_controller')[0] or {})
                            .get('watchdog') == 'brake')
    values, status = _diag_values(diags, 'dynamic_controller')
    assert status.level == DiagnosticStatus.ERROR
    assert '/cmd_vel stale: braking to zero velocity' in status.message
    # /odom stale as well: nothing to brake against -> exactly zero torques
    assert graph.spin_until(lambda: list(torques[-1].data) == [0.0, 0.0], timeout=2.0)
    assert not node.braking
    assert graph.spin_until(lambda: (_diag_values(diags, 'dynamic_controller')[0] or {})
                            .get('watchdog') == 'zero torque')
    assert '/odom stale: zero torque' in _diag_values(diags, 'dynamic_controller')[1].message
    assert all(math.isfinite(v) for t in torques for v in t.data)
    _remove(graph, node)


def test_plant_ignores_bad_torques(graph):
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Float64MultiArray
    from fsmc_ros.nodes.simulated_plant import SimulatedPlantNode
    node = graph.add(SimulatedPlantNode, diagnostic_period=0.1, rate=100.0)
    pub = graph.publisher(Float64MultiArray, '/wheel_torques')
    odoms = graph.collect(Odometry, '/odom')
    diags = graph.collect(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
    assert graph.connected(pub)
    bad = []
    for data in ([], [1.0], [1.0, 2.0, 3.0], [math.nan, 0.0], [0.0, -math.inf]):
        msg = Float64MultiArray()
        msg.data = data
        bad.append(msg)
    _send_each(graph, pub, bad, node.torque_in)
    assert graph.spin_until(lambda: sum(node.torque_in.rejected.values()) == 5)
    assert node.torque_in.rejected == {'empty': 1, 'wrong_size': 2, 'nan_or_inf': 2}
    assert node.tau == (0.0, 0.0)
    assert graph.spin_until(lambda: (_diag_values(diags, 'simulated_plant')[0] or {})
                            .get('/wheel_torques rejected') == '5')
    values, _ = _diag_values(diags, 'simulated_plant')
    assert values['/wheel_torques rejected wrong_size'] == '2'
    assert graph.spin_until(lambda: len(odoms) >= 5)
    for o in odoms:
        assert all(math.isfinite(v) for v in odometry_to_floats(o))
    _remove(graph, node)


def test_invalid_parameter_is_refused_and_old_value_kept(graph):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter
    from fsmc_ros.nodes.kinematic_controller import KinematicControllerNode
    node = graph.add(KinematicControllerNode)
    controller = node.controller
    # through the ROS parameter service, as `ros2 param set` does
    client = graph.probe.create_client(SetParameters, '/kinematic_controller/set_parameters')
    assert graph.spin_until(lambda: client.service_is_ready())

    def call(*params):
        future = client.call_async(SetParameters.Request(
            parameters=[p.to_parameter_msg() for p in params]))
        assert graph.spin_until(future.done)
        return future.result().results[0]

    result = call(Parameter('kinematic.q', value=12.0))   # q must be < p = 10
    assert not result.successful and 'kinematic.q' in result.reason
    assert node.get_parameter('kinematic.q').value == 9.0
    assert node.controller is controller
    result = call(Parameter('kinematic.k', value=-1.0))
    assert not result.successful and 'kinematic.k' in result.reason
    result = call(Parameter('kinematic.law', value='nonsense'))
    assert not result.successful
    result = call(Parameter('fuzzy.s2_range', value=2.0))   # structural: read-only
    assert not result.successful and 'read-only' in result.reason
    result = call(Parameter('odom_timeout', value=-1.0))
    assert not result.successful
    assert node.get_parameter('odom_timeout').value == 0.5
    # a valid change rebuilds the controller, keeping its adaptation state
    controller.g_hat = 1.5
    result = call(Parameter('kinematic.k', value=20.0))
    assert result.successful
    assert node.controller is not controller and node.controller.params.k == 20.0
    assert node.controller.g_hat == 1.5
    result = call(Parameter('kinematic.g_hat_max', value=1.0))
    assert result.successful and node.controller.g_hat == 1.0
    # read-only and descriptor-range refusals (fuzzy.s2_range, odom_timeout = -1 and
    # kinematic.k = -1, outside its FloatingPointRange (0, 1e6]) come from rclpy before the
    # validation callback, which refused kinematic.q and kinematic.law
    assert node.rejected_parameters == 2
    _remove(graph, node)


def _start(module, domain):
    env = localhost_env()
    env['ROS_DOMAIN_ID'] = str(domain)
    return subprocess.Popen([sys.executable, '-m', f'fsmc_ros.nodes.{module}'], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_nodes_exit_cleanly_on_signal(sig):
    domain = 152 if sig == signal.SIGINT else 153
    procs = {m: _start(m, domain) for m in NODE_MODULES}
    probe = Graph(domain)
    try:
        # every node is up (a signal during the imports is Python's, not the node's)
        assert probe.spin_until(lambda: set(NODE_MODULES) <= set(probe.probe.get_node_names()),
                                timeout=30.0)
        for p in procs.values():
            assert p.poll() is None
            p.send_signal(sig)
        for module, p in procs.items():
            _, err = p.communicate(timeout=10)
            assert p.returncode == 0, (module, err)
            assert 'Traceback' not in err, (module, err)
    finally:
        probe.close()
        for p in procs.values():
            if p.poll() is None:
                p.kill()


HANG_AT_EXIT = """
import sys, threading, time
from rclpy.node import Node
from fsmc_ros.nodes.process import EXIT_DUMP_S, run_node


class HangAtExit(Node):
    def __init__(self):
        super().__init__('hang_at_exit')
        print('up', flush=True)

    def finish(self):
        # a thread the interpreter's exit waits for, as a stuck destructor would hold it
        threading.Thread(target=time.sleep, args=(EXIT_DUMP_S + 2.0,),
                         name='stuck_at_exit').start()
        return 0


sys.exit(run_node(HangAtExit))
"""


def test_a_node_whose_exit_hangs_dumps_its_stacks_to_its_log():
    env = localhost_env()
    env['ROS_DOMAIN_ID'] = '155'
    p = subprocess.Popen([sys.executable, '-c', HANG_AT_EXIT], env=env, text=True,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert p.stdout.readline().strip() == 'up'
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=30)
        assert p.returncode == 0, err
        # faulthandler's dump of every thread: the stuck one, and the main thread waiting
        # for it in the interpreter's exit
        from fsmc_ros.nodes.process import EXIT_DUMP_S
        assert err.startswith(f'Timeout (0:00:{int(EXIT_DUMP_S):02d})!'), err
        assert err.count('Thread 0x') == 2 and ' in _shutdown' in err, err
        assert 'Traceback' not in err, err
    finally:
        if p.poll() is None:
            p.kill()


STUCK_IN_A_CALLBACK = """
import sys, time
from rclpy.node import Node
from fsmc_ros.nodes.process import run_node


class StuckInACallback(Node):
    def __init__(self):
        super().__init__('stuck_in_a_callback')
        self.create_timer(0.05, self.stuck_callback)

    def stuck_callback(self):
        print('stuck', flush=True)
        while True:   # the stop flag is never looked at again
            time.sleep(0.05)


sys.exit(run_node(StuckInACallback))
"""


HELD_AT_EXIT = """
import sys, time
from rclpy.node import Node
from fsmc_ros.nodes.process import run_node


class Quiet(Node):
    def __init__(self):
        super().__init__('held_at_exit')
        print('running', flush=True)


code = run_node(Quiet)
print('run over', flush=True)
time.sleep(60)   # held past its run (a destructor that does not return), default handlers
sys.exit(code)
"""


def _stopped_script(script, log, ready, sigint_timeout):
    """Run ``script`` (a node), wait for ``ready`` in its log, stop it: (exit code, log)."""
    from fsmc_ros.graph.processes import stop_processes
    env = localhost_env()
    env['ROS_DOMAIN_ID'] = '153'
    with open(log, 'wb') as out:
        p = subprocess.Popen([sys.executable, '-c', script], env=env, stdout=out,
                             stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 30.0
        while ready not in log.read_text() and time.monotonic() < deadline:
            assert p.poll() is None, log.read_text()
            time.sleep(0.05)
        code = stop_processes({'node': p}, sigint_timeout=sigint_timeout)['node']
        return code, log.read_text()
    finally:
        if p.poll() is None:
            p.kill()


def test_a_node_held_past_its_run_dies_of_sigterm_and_counts_as_killed_at_stop(tmp_path):
    """A fresh-clone bringup once failed on it: a controller whose exit hung, -15."""
    from fsmc_ros.graph.processes import killed_at_stop
    code, text = _stopped_script(HELD_AT_EXIT, tmp_path / 'held.log', 'running', 2.0)
    assert code == -signal.SIGTERM and 'run over' in text, (code, text)
    assert killed_at_stop(code)


def test_a_node_that_ignores_sigint_and_sigterm_leaves_its_stacks_before_sigkill(tmp_path):
    from fsmc_ros.graph.processes import killed_at_stop
    code, text = _stopped_script(STUCK_IN_A_CALLBACK, tmp_path / 'stuck.log', 'stuck', 0.5)
    assert killed_at_stop(code), (code, text)
    assert not killed_at_stop(0) and not killed_at_stop(1) and not killed_at_stop(None)
    # faulthandler's dump, from the SIGUSR2 sent before SIGKILL: where the main thread is
    assert 'Current thread' in text and 'in stuck_callback' in text, text


def test_node_refuses_invalid_parameter_at_start():
    env = localhost_env()
    env['ROS_DOMAIN_ID'] = '154'
    out = subprocess.run([sys.executable, '-m', 'fsmc_ros.nodes.kinematic_controller',
                          '--ros-args', '-p', 'kinematic.q:=11.0'], env=env,
                         capture_output=True, text=True, timeout=30)
    assert out.returncode == 2
    assert 'kinematic.q' in out.stderr and 'Traceback' not in out.stderr


def test_a_velocity_actuated_physics_robot_gets_its_base_limits_in_the_nodes(graph):
    """
    plant.model mujoco with plant.actuation velocity: /cmd_vel is cut to base.* as in fsmc sim.

    (The node once left plant.actuation at its default: the paper robot's config, limits.*
    unbounded, sent 97.6 m/s to a base limited to 0.4.)
    """
    from fsmc_ros.core.config import find_config
    from fsmc_ros.nodes.kinematic_controller import KinematicControllerNode
    from fsmc_ros.nodes.trajectory_generator import TrajectoryGeneratorNode
    args = ['--ros-args', '--params-file', str(find_config('mujoco_paper_robot.yaml')),
            '-p', 'plant.actuation:=velocity', '-p', 'base.v_max:=0.4',
            '-p', 'base.omega_max:=0.3']
    node = KinematicControllerNode(context=graph.ctx, cli_args=args)
    try:
        assert node.get_parameter('limits.v_max').value == math.inf
        limits = node.controller.limiter.limits
        assert (limits.v_max, limits.omega_max) == (0.4, 0.3)
    finally:
        node.destroy_node()
    gen = TrajectoryGeneratorNode(context=graph.ctx, cli_args=args)
    try:
        assert gen.config.plant.commands_velocity
    finally:
        gen.destroy_node()


@pytest.mark.parametrize('name', ['paper.yaml', 'real_base.yaml'])
def test_params_files_load_into_the_nodes(graph, name):
    from fsmc_ros.core.config import find_config
    from fsmc_ros.nodes.kinematic_controller import KinematicControllerNode
    path = str(find_config(name))
    node = KinematicControllerNode(context=graph.ctx,
                                   cli_args=['--ros-args', '--params-file', path])
    try:
        v_max = node.get_parameter('limits.v_max').value
        if name == 'paper.yaml':
            assert v_max == math.inf and node.get_parameter('kinematic.k').value == 30.0
        else:
            assert v_max == 0.5 and node.get_parameter('odom_timeout').value == 0.25
            assert node.controller.limiter.limits.v_max == 0.5
            assert node.get_parameter('use_stamped_cmd_vel').value is True
    finally:
        node.destroy_node()
