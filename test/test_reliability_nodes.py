"""
Node faults over localhost DDS: death and restart, /odom overload, hostile parameters.

Every node runs in its own OS process (``python -m fsmc_ros.nodes.<name>``), started and
stopped by pid here; a probe node in this process (its own rclpy Context) watches the graph.

- Death and restart (realtime graph, real-base-like watchdogs of 0.3 s): SIGKILL the plant,
  the trajectory generator, then the kinematic controller, each mid-run; the controllers
  command zero (or brake) within the watchdog timeout and say so on /diagnostics; a fresh
  process with the same parameters resumes the loop, which converges again.
- Overload: /odom as fast as a Python publisher manages into the kinematic controller for
  10 s: the latest sample wins, RSS bounded, /cmd_vel never above ``max_rate``, never a NaN.
- Hostile parameters: every declared parameter of every node set at runtime, through the
  node's parameter services, to NaN, inf, a negative, zero, a wrong type and 1e308 where its
  range excludes them: each refused with a reason, old value kept, node still publishing.
"""

import math
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip('rclpy')

from fsmc_ros.core.config import load_config  # noqa: E402
from fsmc_ros.graph.plan import graph_params_file  # noqa: E402
from fsmc_ros.graph.processes import stop_processes  # noqa: E402
from fsmc_ros.nodes.base import common_node_params  # noqa: E402
from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from fsmc_ros.nodes.process import localhost_env  # noqa: E402
from fsmc_ros.nodes.qos import DATA_QOS, DIAGNOSTICS_QOS, STATE_QOS  # noqa: E402
from test_nodes_units import Graph  # noqa: E402

pytestmark = pytest.mark.graph

WATCHDOG = 0.3      # [s] every input watchdog of the graph (a real base uses 0.2-0.5 s)
SLACK = 0.35        # [s] watchdog period (0.02 s) + scheduling on a loaded 2-core machine
CONVERGED = 0.05    # [m] position error of a converged loop
REALTIME_LIMITS = {'dynamic.tau_max': 10.0, 'limits.v_max': 4.0, 'limits.omega_max': 8.0}


def _config(**extra):
    """Paper law on the consistent (left-turning) circle: converges from any restart pose."""
    overrides = dict(REALTIME_LIMITS, **{'scenario.reference': 'consistent',
                                         'scenario.duration': 600.0, 'kinematic.law': 'paper'})
    for d in ('dv', 'domega', 'r_v', 'r_omega'):
        overrides[f'disturbance.{d}.shape'] = 'none'
    overrides.update(extra)
    return load_config(None, overrides)


def rss_kb(pid, field='VmRSS'):
    """``VmRSS`` or ``VmHWM`` (peak) of a process [kB] from /proc/<pid>/status."""
    with open(f'/proc/{pid}/status') as f:
        for line in f:
            if line.startswith(field + ':'):
                return int(line.split()[1])
    raise KeyError(field)


class LiveGraph:
    """Node processes started from one params file, and a probe recording what they say."""

    def __init__(self, domain, config, node_params, watch_odom=True):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import TwistStamped
        from nav_msgs.msg import Odometry
        from std_msgs.msg import Float64MultiArray
        self.logs = Path(tempfile.mkdtemp(prefix='fsmc_reliability_'))
        self.params = graph_params_file(config, 'realtime', self.logs, node_params)
        self.env = localhost_env()
        self.env['ROS_DOMAIN_ID'] = str(domain)
        self.env['PYTHONUNBUFFERED'] = '1'
        self.procs = {}
        self._files = []
        self.g = Graph(domain)
        self.cmds, self.torques, self.states, self.odoms, self.diags = [], [], [], [], []
        now = time.monotonic
        probe = self.g.probe
        probe.create_subscription(TwistStamped, '/cmd_vel', lambda m: self.cmds.append(
            (now(), m.twist.linear.x, m.twist.angular.z)), DATA_QOS)
        probe.create_subscription(Float64MultiArray, '/wheel_torques', lambda m: self.torques
                                  .append((now(), tuple(m.data))), DATA_QOS)
        probe.create_subscription(Float64MultiArray, '/kinematic_controller/state',
                                  lambda m: self.states.append((now(), m.data[0], m.data[1])),
                                  STATE_QOS)
        if watch_odom:   # not under a 10 kHz /odom flood: this Python probe would lag
            probe.create_subscription(Odometry, '/odom', lambda m: self.odoms.append(
                (now(), m.twist.twist.linear.x)), DATA_QOS)
        probe.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag,
                                  DIAGNOSTICS_QOS)

    def _on_diag(self, msg):
        t = time.monotonic()
        for s in msg.status:
            self.diags.append((t, s.name, s.level, s.message,
                               {kv.key: kv.value for kv in s.values}))

    def start(self, name):
        out = open(self.logs / f'{name}.log', 'ab')
        self._files.append(out)
        self.procs[name] = subprocess.Popen(
            [sys.executable, '-m', f'fsmc_ros.nodes.{name}', '--ros-args', '--params-file',
             str(self.params)], env=self.env, stdout=out, stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL, start_new_session=True)

    def kill(self, name):
        p = self.procs.pop(name)
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=10)
        return time.monotonic()

    def alive(self):
        dead = {n: p.poll() for n, p in self.procs.items() if p.poll() is not None}
        assert not dead, f'died: {dead} (logs in {self.logs})'

    def spin_until(self, predicate, timeout):
        return self.g.spin_until(predicate, timeout=timeout)

    def error_since(self, t0, n=40):
        """Largest controller position error of the last ``n`` states after ``t0`` [m]."""
        last = [math.hypot(x, y) for t, x, y in self.states[-n:] if t >= t0]
        return max(last) if len(last) == n else math.inf

    def wait_converged(self, t0, timeout=40.0):
        ok = self.spin_until(lambda: self.error_since(t0) < CONVERGED, timeout)
        self.alive()
        assert ok, f'no convergence after {timeout} s: error {self.error_since(t0, 10):.3g} m'
        return time.monotonic()

    def diag(self, name, t0, predicate):
        """First status of ``name`` after ``t0`` that satisfies ``predicate``, else None."""
        for t, n, level, message, values in self.diags:
            if n == name and t >= t0 and predicate(level, message, values):
                return t, level, message, values
        return None

    def close(self):
        codes = stop_processes(self.procs)
        for f in self._files:
            f.close()
        self.g.close()
        return codes


@pytest.fixture(scope='module')
def live():
    """Start the realtime graph with 0.3 s watchdogs and wait until it has converged."""
    params = {
        'simulated_plant': {'start_time': 0.0, 'torque_timeout': WATCHDOG, 'rate': 200.0},
        'trajectory_generator': {'start_time': 0.0, 'rate': 200.0},
        'kinematic_controller': {'odom_timeout': WATCHDOG, 'reference_timeout': WATCHDOG,
                                 'diagnostic_period': 0.1},
        'dynamic_controller': {'cmd_vel_timeout': WATCHDOG, 'odom_timeout': WATCHDOG,
                               'diagnostic_period': 0.1},
    }
    lg = LiveGraph(211, _config(), params)
    try:
        for name in ('kinematic_controller', 'dynamic_controller', 'simulated_plant',
                     'trajectory_generator'):
            lg.start(name)
        lg.wait_converged(0.0, timeout=60.0)
        # every probe subscription has matched its publisher and receives: a match made late
        # (seen: /cmd_vel only seconds after the states) would read as a late reaction
        n = {key: len(getattr(lg, key)) for key in ('cmds', 'torques', 'odoms')}
        assert lg.spin_until(lambda: all(len(getattr(lg, k)) > n[k] for k in n), 30.0), \
            {k: len(getattr(lg, k)) for k in n}
        yield lg
    finally:
        codes = lg.close()
    # every process (the restarted ones too) exits cleanly on SIGINT at the end
    assert all(c == 0 for c in codes.values()), (codes, lg.logs)


def _first_after(items, t0, predicate):
    for item in items:
        if item[0] >= t0 and predicate(item):
            return item
    return None


def _is_zero_cmd(c):
    return c[1] == 0.0 and c[2] == 0.0


def _is_zero_torque(tq):
    return tq[1] == (0.0, 0.0)


def _resume_and_converge(live, name, t_restart):
    """Non-zero commands again, both controllers' watchdogs re-armed, converged again."""
    assert live.spin_until(lambda: _first_after(live.cmds, t_restart,
                                                lambda c: not _is_zero_cmd(c)), 40.0)
    assert live.spin_until(lambda: _first_after(live.torques, t_restart,
                                                lambda t: not _is_zero_torque(t)), 10.0)
    t_resumed = _first_after(live.cmds, t_restart, lambda c: not _is_zero_cmd(c))[0]
    for node in ('kinematic_controller', 'dynamic_controller'):
        assert live.spin_until(lambda: live.diag(
            node, t_resumed, lambda lv, msg, v: v.get('watchdog') == 'armed'
            and lv < DiagnosticStatus.ERROR and 'stale' not in msg), 10.0), node
    t_conv = live.wait_converged(t_resumed, timeout=40.0)
    print(f'\n{name}: restart -> commands {t_resumed - t_restart:.2f} s, '
          f'-> converged (< {CONVERGED} m) {t_conv - t_resumed:.2f} s later')
    live.alive()


@pytest.mark.realtime
def test_plant_sigkill_zero_commands_then_restart_converges(live):
    t_kill = live.kill('simulated_plant')
    assert live.spin_until(lambda: _first_after(live.cmds, t_kill, _is_zero_cmd)
                           and _first_after(live.torques, t_kill, _is_zero_torque),
                           WATCHDOG + SLACK + 2.0)
    t_cmd = _first_after(live.cmds, t_kill, _is_zero_cmd)[0]
    t_tq = _first_after(live.torques, t_kill, _is_zero_torque)[0]
    print(f'\nplant killed: zero /cmd_vel after {t_cmd - t_kill:.3f} s, zero /wheel_torques '
          f'after {t_tq - t_kill:.3f} s (watchdogs {WATCHDOG} s)')
    assert t_cmd - t_kill < WATCHDOG + SLACK
    assert t_tq - t_kill < WATCHDOG + SLACK
    for node, value in (('kinematic_controller', 'zero command'),
                        ('dynamic_controller', 'zero torque')):
        assert live.spin_until(lambda: live.diag(
            node, t_kill, lambda lv, msg, v: v.get('watchdog') == value
            and lv == DiagnosticStatus.ERROR and '/odom stale' in msg), 2.0), node
    live.g.spin_for(1.0)   # the plant stays dead: nothing but zeros from both controllers
    assert all(_is_zero_cmd(c) for c in live.cmds if c[0] > t_cmd)
    assert all(_is_zero_torque(t) for t in live.torques if t[0] > t_tq)
    live.alive()
    t_restart = time.monotonic()
    live.start('simulated_plant')   # fresh process, same parameters: back at the start pose
    _resume_and_converge(live, 'plant', t_restart)


@pytest.mark.realtime
def test_generator_sigkill_robot_brakes_then_restart_converges(live):
    t_kill = live.kill('trajectory_generator')
    assert live.spin_until(lambda: _first_after(live.cmds, t_kill, _is_zero_cmd),
                           WATCHDOG + SLACK + 2.0)
    t_cmd = _first_after(live.cmds, t_kill, _is_zero_cmd)[0]
    assert t_cmd - t_kill < WATCHDOG + SLACK
    assert live.spin_until(lambda: live.diag(
        'kinematic_controller', t_kill, lambda lv, msg, v: v.get('watchdog') == 'zero command'
        and lv == DiagnosticStatus.ERROR and '/reference stale' in msg), 2.0)
    # /odom is alive: the dynamic controller follows the zero velocity demand and brakes
    live.g.spin_for(1.5)
    assert all(_is_zero_cmd(c) for c in live.cmds if c[0] > t_cmd)
    speeds = [abs(v) for t, v in live.odoms if t > time.monotonic() - 0.3]
    assert speeds and max(speeds) < 0.05, max(speeds or [math.inf])
    braking = [t for t in live.torques if t[0] > t_cmd]
    assert braking and all(math.isfinite(x) for t in braking for x in t[1])
    assert any(not _is_zero_torque(t) for t in braking)   # a law output, not a held torque
    print(f'\ngenerator killed: zero /cmd_vel after {t_cmd - t_kill:.3f} s; robot speed '
          f'{max(speeds):.3g} m/s 1.5 s later')
    live.alive()
    t_restart = time.monotonic()
    live.start('trajectory_generator')   # fresh: its reference restarts at t = 0
    _resume_and_converge(live, 'generator', t_restart)


@pytest.mark.realtime
def test_kinematic_sigkill_robot_brakes_to_rest_then_restart_converges(live):
    last = live.torques[-1][1]
    assert last != (0.0, 0.0)
    speed0 = max(abs(v) for t, v in live.odoms[-20:])
    assert speed0 > 0.5   # it was moving on the circle
    t_kill = live.kill('kinematic_controller')
    assert live.spin_until(lambda: live.diag(
        'dynamic_controller', t_kill, lambda lv, msg, v: v.get('watchdog') == 'brake'
        and lv == DiagnosticStatus.ERROR
        and '/cmd_vel stale: braking to zero velocity' in msg), WATCHDOG + SLACK + 2.0)
    t_brake = live.diag('dynamic_controller', t_kill,
                        lambda lv, msg, v: v.get('watchdog') == 'brake')[0]
    assert t_brake - t_kill < WATCHDOG + SLACK + 0.1   # + one diagnostic period
    # documented behaviour: the torque law with V_c = 0 (a braking torque), never the last
    # torque held, never a coast on zero torques; the robot comes to rest
    assert live.spin_until(lambda: (lambda s: s and max(s) < 0.05)(
        [abs(v) for t, v in live.odoms if t > time.monotonic() - 0.3]), 5.0), \
        max(abs(v) for t, v in live.odoms[-20:])
    t_rest = time.monotonic()
    braking = [t for t in live.torques if t[0] > t_brake]
    assert braking and all(math.isfinite(x) for t in braking for x in t[1])
    assert any(not _is_zero_torque(t) for t in braking)   # a law output
    assert all(t[1] != last for t in braking)              # not the last torque held
    speeds = [abs(v) for t, v in live.odoms if t > t_rest - 0.3]
    print(f'\nkinematic killed: braking after {t_brake - t_kill:.3f} s (last torque was '
          f'{last[0]:.3g}, {last[1]:.3g} N*m); robot {speed0:.3g} m/s -> '
          f'{max(speeds):.3g} m/s {t_rest - t_kill:.2f} s after the kill')
    live.alive()
    t_restart = time.monotonic()
    live.start('kinematic_controller')
    _resume_and_converge(live, 'kinematic', t_restart)


# --------------------------------------------------------------------------- hostile parameters

NODE_OUTPUT = {'trajectory_generator': '/reference', 'simulated_plant': '/odom',
               'kinematic_controller': '/cmd_vel', 'dynamic_controller': '/wheel_torques'}


def _node_meta(module):
    """Spec of every fsmc parameter of a node: the core's, and its own (as core-style dicts)."""
    import importlib
    from fsmc_ros.core.config import parameter_specs
    meta = dict(parameter_specs())
    own = dict(common_node_params(),
               **importlib.import_module(f'fsmc_ros.nodes.{module}').node_params())
    for name, p in own.items():
        meta[name] = {'lo': p.lo, 'hi': p.hi, 'lo_open': p.lo_open, 'hi_open': False,
                      'allow_inf': p.hi == math.inf, 'choices': p.choices,
                      'integer': isinstance(p.default, int) and not isinstance(p.default, bool)}
    return meta


def _allowed(meta, x):
    """Return whether number ``x`` is inside the documented range (mirrors the validation)."""
    if math.isnan(x) or (math.isinf(x) and not meta['allow_inf']):
        return False
    lo, hi = meta['lo'], meta['hi']
    return not (x < lo or x > hi or (meta['lo_open'] and x == lo)
                or (meta['hi_open'] and x == hi))


def hostile_values(value, meta, read_only):
    """NaN, inf, negative, zero, wrong type and extreme values the parameter's range excludes."""
    if isinstance(value, bool):
        return ['true', 1]
    if isinstance(value, str) and meta and meta.get('auto'):
        # 'auto' or a number in the range (dynamically typed): another word, or a number out
        numbers = [math.nan, math.inf, -1.0, 0.0, 1e308]
        return ['nonsense', ''] + [v for v in numbers if not _allowed(meta, v)]
    if isinstance(value, str):
        bad = [1.5]
        if read_only or (meta and meta.get('choices')):
            bad += ['nonsense', '']
        return bad
    if isinstance(value, list):
        n = len(value)
        return [[math.nan] * n, [math.inf] * n, [1e308] * n, [0.0] * (n + 1), 'text']
    if meta is None:   # declared by rclpy itself, no range known: wrong types only
        return ['text']
    if read_only:
        return ['text', value + 1]
    if meta['integer']:
        numbers = [-1, 0, 2 ** 62, -2 ** 62]
        return [v for v in numbers if not _allowed(meta, v)] + [1.5, 'text', math.nan]
    numbers = [math.nan, math.inf, -math.inf, -1.0, 0.0, 1e308, -1e308]
    return [v for v in numbers if not _allowed(meta, v)] + ['text', True]


def _same(a, b):
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return a == b


def test_hostile_parameters_refused_with_reason_nodes_unaffected():
    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import (DescribeParameters, GetParameters, ListParameters,
                                    SetParameters)
    from rclpy.parameter import Parameter, parameter_value_to_python
    params = {'simulated_plant': {'start_time': 0.0, 'rate': 100.0},
              'trajectory_generator': {'start_time': 0.0, 'rate': 100.0}}
    lg = LiveGraph(212, _config(), params)
    from diagnostic_msgs.msg import DiagnosticArray  # noqa: F401  (recorded by LiveGraph)
    counts = {topic: [0] for topic in NODE_OUTPUT.values()}
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Float64MultiArray
    types = {'/reference': Odometry, '/odom': Odometry, '/cmd_vel': TwistStamped,
             '/wheel_torques': Float64MultiArray}
    for topic, c in counts.items():
        lg.g.probe.create_subscription(types[topic], topic,
                                       lambda _m, c=c: c.__setitem__(0, c[0] + 1),
                                       DATA_QOS)
    t_start = time.monotonic()
    try:
        for name in NODE_OUTPUT:
            lg.start(name)

        def call(node, srv, request):
            client = lg.g.probe.create_client(srv, f'/{node}/{srv.__name__.lower()}'
                                              .replace('parameters', '_parameters'))
            assert lg.spin_until(client.service_is_ready, 40.0), (node, srv)
            future = client.call_async(request)
            assert lg.spin_until(future.done, 30.0), (node, srv)
            lg.g.probe.destroy_client(client)
            return future.result()

        assert lg.spin_until(lambda: all(c[0] > 10 for c in counts.values()), 60.0), counts
        total = refused = 0
        admits_extreme = set()
        for node, topic in NODE_OUTPUT.items():
            meta_all = _node_meta(node)
            names = list(call(node, ListParameters, ListParameters.Request()).result.names)
            descs = call(node, DescribeParameters, DescribeParameters.Request(names=names))
            descs = dict(zip(names, descs.descriptors))
            values = call(node, GetParameters, GetParameters.Request(names=names)).values
            before = {n: parameter_value_to_python(v) for n, v in zip(names, values)}
            batch = []
            for n in names:
                meta = meta_all.get(n) if n != 'use_sim_time' else None
                if meta is not None and not meta['integer'] and isinstance(before[n], float) \
                        and _allowed(meta, 1e308):
                    admits_extreme.add(n)
                for bad in hostile_values(before[n], meta, descs[n].read_only):
                    batch.append(Parameter(n, value=bad))
            assert any(p.type_ == Parameter.Type.DOUBLE for p in batch)
            result = call(node, SetParameters, SetParameters.Request(
                parameters=[p.to_parameter_msg() for p in batch])).results
            assert len(result) == len(batch)
            for p, r in zip(batch, result):
                assert not r.successful, f'{node}: {p.name} = {p.value!r} was accepted'
                assert r.reason.strip(), f'{node}: {p.name} = {p.value!r} refused, no reason'
            total += len(batch)
            refused += sum(not r.successful for r in result)
            values = call(node, GetParameters, GetParameters.Request(names=names)).values
            after = {n: parameter_value_to_python(v) for n, v in zip(names, values)}
            for n in names:
                assert _same(after[n], before[n]), (node, n, before[n], after[n])
            assert all(v.type != ParameterType.PARAMETER_NOT_SET for v in values)
        # every node still alive and publishing its output (and diagnostics) afterwards
        lg.alive()
        mark = {t: c[0] for t, c in counts.items()}
        t_mark = time.monotonic()
        assert lg.spin_until(lambda: all(c[0] > mark[t] + 20 for t, c in counts.items()),
                             20.0), (mark, counts)
        for node in NODE_OUTPUT:
            assert lg.spin_until(lambda: lg.diag(node, t_mark, lambda *a: True), 10.0), node
        assert lg.diag('kinematic_controller', t_mark, lambda lv, msg, v: int(
            v.get('parameter changes refused', '0')) > 0)
        lg.alive()
        print(f'\nhostile parameters: {refused} of {total} refused with a reason over 4 nodes '
              f'in {time.monotonic() - t_start:.1f} s; in-range extremes admitted by the '
              f'documented ranges (hi = inf; not sent): {len(admits_extreme)}, e.g. '
              f'{", ".join(sorted(admits_extreme)[:4])}')
    finally:
        codes = lg.close()
    assert all(c == 0 for c in codes.values()), (codes, lg.logs)


# --------------------------------------------------------------------------- overload

FLOOD_SECONDS = 10.0
FLOOD_RATE = 10_000.0   # [Hz] target of the /odom flood (a Python publisher may do less)
MAX_RATE = 200.0        # [Hz] the kinematic controller's configured control rate (max_rate)
MIN_SHARE = 0.5         # the loop keeps stepping at >= this share of it under the flood
RSS_BOUND_KB = 20 * 1024

FLOOD = r'''
import json, sys, time
import rclpy
from nav_msgs.msg import Odometry
from fsmc_ros.core.config import load_config
from fsmc_ros.core.trajectory import trajectory_from_scenario
from fsmc_ros.nodes.messages import make_odometry
from fsmc_ros.nodes.qos import DATA_QOS
seconds, rate = float(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = rclpy.create_node('odom_flood')
odom_pub = node.create_publisher(Odometry, '/odom', DATA_QOS)
ref_pub = node.create_publisher(Odometry, '/reference', DATA_QOS)
deadline = time.monotonic() + 60.0
while odom_pub.get_subscription_count() < 1 or ref_pub.get_subscription_count() < 1:
    assert time.monotonic() < deadline, 'kinematic_controller never subscribed'
    time.sleep(0.05)
time.sleep(0.5)
traj = trajectory_from_scenario(load_config(None, {'scenario.reference': 'consistent'}).scenario)
clock = node.get_clock()
t0 = time.monotonic()
ref_due, n, refs, last_ns = t0, 0, 0, 0
while True:
    now = time.monotonic()
    el = now - t0
    if el >= seconds:
        break
    r = traj.evaluate(el)
    if now >= ref_due:   # /reference at its normal rate, 200 Hz
        ns = clock.now().nanoseconds
        ref_pub.publish(make_odometry(ns, 'odom', 'reference', r.x_r, r.y_r, r.theta_r,
                                             r.v_r, r.omega_r))
        refs += 1
        ref_due += 0.005
    if n >= el * rate:
        continue
    ns = max(clock.now().nanoseconds, last_ns + 1)
    last_ns = ns
    odom_pub.publish(make_odometry(ns, 'odom', 'base_link', r.x_r - 0.1, r.y_r + 0.05,
                                          r.theta_r, r.v_r, r.omega_r))
    n += 1
end = time.monotonic()
print(json.dumps({'odom': n, 'refs': refs, 't0': t0, 't1': end}), flush=True)
node.destroy_node()
rclpy.try_shutdown()
'''


@pytest.mark.realtime
def test_odom_flood_keeps_latest_bounded_memory_rate_no_nan():
    import json
    from geometry_msgs.msg import TwistStamped
    from rclpy.qos import QoSProfile
    cfg = _config()
    lg = LiveGraph(213, cfg, {'kinematic_controller': {
        'odom_timeout': WATCHDOG, 'reference_timeout': WATCHDOG, 'max_rate': MAX_RATE}},
        watch_odom=False)
    got = []
    lg.g.probe.create_subscription(TwistStamped, '/cmd_vel', lambda m: got.append(
        (time.monotonic(), m.twist.linear.x, m.twist.angular.z)), QoSProfile(depth=1000))
    flood = None
    try:
        lg.start('kinematic_controller')
        pid = lg.procs['kinematic_controller'].pid
        assert lg.spin_until(lambda: lg.g.probe.count_publishers('/cmd_vel') >= 1, 60.0)
        # a few states from the probe until a command comes back: the probe's /cmd_vel reader
        # has matched the controller's writer (a match can come seconds after discovery)
        from nav_msgs.msg import Odometry
        from fsmc_ros.nodes.messages import make_odometry
        pokes = [lg.g.probe.create_publisher(Odometry, topic, DATA_QOS)
                 for topic in ('/reference', '/odom')]

        def poke():
            ns = lg.g.probe.get_clock().now().nanoseconds
            for pub, y in zip(pokes, (0.0, 0.05)):
                pub.publish(make_odometry(ns, 'odom', 'base_link', 1.0, y, 1.6, 0.5, 0.5))
            return bool(got)
        assert lg.spin_until(poke, 60.0), 'no /cmd_vel reached the probe'
        lg.g.spin_for(1.0)
        got.clear()
        rss0 = rss_kb(pid)
        flood = subprocess.Popen([sys.executable, '-c', FLOOD, str(FLOOD_SECONDS),
                                  str(FLOOD_RATE)], env=lg.env, stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True)
        assert lg.spin_until(lambda: flood.poll() is not None, FLOOD_SECONDS + 90.0)
        out, err = flood.communicate(timeout=10)
        assert flood.returncode == 0, err
        info = json.loads(out.strip().splitlines()[-1])
        lg.g.spin_for(0.5)
        lg.alive()
        hwm, rss1 = rss_kb(pid, 'VmHWM'), rss_kb(pid)
        t0, t1 = info['t0'], info['t1']
        odom_rate = info['odom'] / (t1 - t0)
        inside = [c for c in got if t0 + 1.0 <= c[0] <= t1 - 0.5]   # steady part of the flood
        cmd_rate = len(inside) / (t1 - 0.5 - t0 - 1.0)
        print(f'\n/odom flood: {info["odom"]} messages in {t1 - t0:.2f} s = {odom_rate:.0f} Hz '
              f'(target {FLOOD_RATE:.0f}), /reference {info["refs"] / (t1 - t0):.0f} Hz; '
              f'/cmd_vel {cmd_rate:.1f} Hz (max_rate {MAX_RATE:g}); kinematic_controller RSS '
              f'{rss0 / 1024:.1f} MB before, {rss1 / 1024:.1f} MB after, peak (VmHWM) '
              f'{hwm / 1024:.1f} MB')
        assert all(math.isfinite(v) and math.isfinite(w) for _, v, w in got)
        assert any(v != 0.0 for _, v, w in inside)   # it tracked, not only watchdog zeros
        # never above the configured rate (without max_rate it followed the flood: 461 Hz);
        # here 195-197 Hz under a 10 kHz flood, the raw /odom costing the node ~2 us each
        assert MIN_SHARE * MAX_RATE <= cmd_rate <= 1.2 * MAX_RATE, cmd_rate
        assert rss1 - rss0 < RSS_BOUND_KB and hwm - rss0 < RSS_BOUND_KB, (rss0, rss1, hwm)
        # it stayed responsive: after the flood /odom is stale, a zero command follows
        assert lg.spin_until(lambda: got and got[-1][1] == 0.0 and got[-1][2] == 0.0, 5.0)
    finally:
        if flood is not None and flood.poll() is None:
            flood.kill()
            flood.wait(timeout=10)
        codes = lg.close()
    assert all(c == 0 for c in codes.values()), (codes, lg.logs)
