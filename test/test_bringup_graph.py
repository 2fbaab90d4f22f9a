"""The whole graph, one process per node: lockstep equals simulate(); realtime converges."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip('rclpy')

from fsmc_ros.core.config import load_config  # noqa: E402
from fsmc_ros.core.simulation import simulate  # noqa: E402
from fsmc_ros.commands.report import RUN_LABELS  # noqa: E402
from fsmc_ros.graph import GraphError, run_graph  # noqa: E402

pytestmark = pytest.mark.graph


def test_lockstep_graph_equals_offline_simulation():
    config = load_config(None, {'scenario.duration': 3.0, 'scenario.dt': 0.01})
    result = run_graph(config, 'lockstep', domain_id=160)
    offline = simulate(config)
    assert len(result.series['t']) == len(offline['t']) == 301
    np.testing.assert_allclose(result.series['t'], offline['t'], rtol=0, atol=1e-12)
    for name in ('x', 'y'):
        np.testing.assert_allclose(result.series[name], offline[name], rtol=0, atol=1e-9)
    dtheta = np.angle(np.exp(1j * (result.series['theta'] - offline['theta'])))
    assert np.max(np.abs(dtheta)) < 1e-9
    for name in ('v', 'omega', 'x_e', 'y_e', 'theta_e', 'g_hat', 'v_c', 'omega_c'):
        np.testing.assert_allclose(result.series[name], offline[name], rtol=0, atol=1e-9,
                                   err_msg=name)
    np.testing.assert_allclose(result.series['tau_r'], offline['tau_r'], rtol=1e-9,
                               atol=1e-7)
    expected = offline.metrics()
    for key in ('mean_abs_xe', 'mean_abs_ye', 'mean_abs_theta_e', 'final_position_error'):
        assert result.metrics[key] == pytest.approx(expected[key], abs=1e-9)
    assert result.metrics['convergence_time_before_s'] == expected['convergence_time_before_s']
    assert all(code == 0 for code in result.exit_codes.values()), result.exit_codes


# The paper's gains give wheel torques of several hundred N*m in the first steps; held over a
# scheduling delay of a few ms on a loaded machine they throw the robot off. A real base has
# limits: with these (the core limiter and torque clamp) the loop is robust to that jitter
# and still converges in about 2 s offline.
REALTIME_LIMITS = {'dynamic.tau_max': 10.0, 'limits.v_max': 4.0, 'limits.omega_max': 8.0}


def test_realtime_graph_converges_on_the_circle():
    from fsmc_ros.core.trajectory import trajectory_from_scenario
    config = load_config(None, dict(REALTIME_LIMITS, **{
        'scenario.duration': 4.5, 'scenario.reference': 'consistent'}))
    result = run_graph(config, 'realtime', domain_id=161)
    s = result.series
    t = s['t']
    # true tracking error: the robot pose (/odom) against the reference at the same stamp
    ref = trajectory_from_scenario(config.scenario).evaluate(t)
    err = np.hypot(s['x'] - ref.x_r, s['y'] - ref.y_r)
    assert np.all(np.isfinite(err))
    assert err[0] > 1.0   # it started from the paper's initial error
    window = (t >= 3.8) & (t <= 4.0)
    assert window.sum() >= 10, 'too few controller steps near t = 4 s'
    assert np.max(err[window]) < 0.05, np.max(err[window])
    # the controller's own error (against the latest /reference it had) agrees on average
    assert np.median(np.hypot(s['x_e'], s['y_e'])[window]) < 0.05
    assert np.max(np.abs(s['tau_r'])) <= 10.0 + 1e-9
    assert all(code == 0 for code in result.exit_codes.values()), result.exit_codes


def test_run_graph_names_a_node_that_died():
    config = load_config(None, {'scenario.duration': 0.05, 'scenario.dt': 0.01})
    # out of the descriptor's range [0, 3600] s: the node refuses it at start and exits 2
    with pytest.raises(GraphError, match='kinematic_controller.*exit code 2'):
        run_graph(config, 'lockstep', domain_id=162,
                  node_params={'kinematic_controller': {'odom_timeout': -5.0}})


def test_bringup_cli_prints_metrics_json():
    out = subprocess.run(
        [sys.executable, '-m', 'fsmc_ros.cli', 'bringup', '--mode', 'lockstep', '--duration',
         '0.2', '--dt', '0.01', '--json'],
        capture_output=True, text=True, timeout=120,
        env=dict(__import__('os').environ, ROS_DOMAIN_ID='163'))
    assert out.returncode == 0, out.stderr
    metrics = json.loads(out.stdout)
    offline = simulate(load_config(None, {'scenario.duration': 0.2,
                                          'scenario.dt': 0.01})).metrics()
    assert set(offline) <= set(metrics)
    assert metrics['samples'] == 21
    assert math.isclose(metrics['mean_abs_xe'], offline['mean_abs_xe'], abs_tol=1e-9)


def test_lockstep_equals_offline_with_noise_mismatch_and_limits():
    config = load_config(None, {
        'scenario.duration': 0.5, 'scenario.dt': 0.005, 'scenario.trajectory': 'specific',
        'scenario.initial_error': [3.0, 2.0, math.pi / 6], 'plant.odom_noise_xy': 0.002,
        'plant.odom_noise_theta': 0.01, 'plant.mass_scale': 1.2, 'disturbance.dv.start': 0.0,
        'limits.v_max': 3.0, 'limits.accel_v_max': 50.0, 'dynamic.tau_max': 20.0})
    result = run_graph(config, 'lockstep', domain_id=164)
    offline = simulate(config)
    for name in ('x', 'y', 'x_e', 'y_e', 'theta_e', 'v_c', 'g_hat', 'tau_r', 'tau_l'):
        np.testing.assert_allclose(result.series[name], offline[name], rtol=0, atol=1e-9,
                                   err_msg=name)


# per-step topics of a lockstep run of n steps: one message per t_0 .. t_n; the generator
# sends the reference of the next tick ahead, so /reference also has t_{n+1}
PER_STEP = ('/clock', '/odom', '/joint_states', '/disturbance', '/cmd_vel', '/wheel_torques',
            '/kinematic_controller/state', '/dynamic_controller/state')


def test_lockstep_bringup_record_keeps_every_message_and_analyze_equals_sim(tmp_path):
    import os
    import time
    from fsmc_ros.bag import BagReader
    from fsmc_ros.bag.arrays import read_arrays
    bag = tmp_path / 'rec'
    scenario = ['--reference', 'consistent', '--duration', '1', '--dt', '0.001']
    env = dict(os.environ, ROS_DOMAIN_ID='165')
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    t0 = time.monotonic()
    out = subprocess.run(
        [sys.executable, '-m', 'fsmc_ros.cli', 'bringup', '--mode', 'lockstep', *scenario,
         '--record', str(bag), '--json'], capture_output=True, text=True, timeout=300,
        env=env)
    wall = time.monotonic() - t0
    assert out.returncode == 0, out.stderr
    print(f'\nbringup --record, 1001 steps at dt = 1 ms: {wall:.1f} s wall')
    n = 1000
    with BagReader(bag) as reader:   # finished: summary and metadata.yaml (not recovered)
        assert (bag / 'metadata.yaml').exists()
        counts = {name: info.count for name, info in reader.topics.items()}
        arrays = read_arrays(reader, ['/odom', '/cmd_vel', '/reference', '/joint_states'])
    for topic in PER_STEP:
        assert counts.get(topic) == n + 1, (topic, counts)
    assert counts.get('/reference') == n + 2, counts
    for topic, k in (('/odom', n + 1), ('/cmd_vel', n + 1), ('/joint_states', n + 1),
                     ('/reference', n + 2)):
        stamps = arrays[topic]['stamp']
        np.testing.assert_allclose(np.sort(stamps), np.arange(k) * 0.001, rtol=0,
                                   atol=1e-9, err_msg=topic)
    analyzed = json.loads(subprocess.run(
        [sys.executable, '-m', 'fsmc_ros.cli', 'analyze', str(bag), '--json'],
        capture_output=True, text=True, timeout=120, check=True).stdout)
    simulated = json.loads(subprocess.run(
        [sys.executable, '-m', 'fsmc_ros.cli', 'sim', *scenario, '--json'],
        capture_output=True, text=True, timeout=120, check=True).stdout)
    bringup = json.loads(out.stdout)
    for key, expected in simulated.items():
        if key in RUN_LABELS:
            assert bringup[key] == expected, key   # analyze has no scenario labels
            continue
        for got in (analyzed[key], bringup[key]):
            if isinstance(expected, float) and got is not None:
                assert math.isclose(got, expected, rel_tol=0, abs_tol=1e-9), \
                    (key, got, expected)
            else:
                assert got == expected, (key, got, expected)
    assert set(analyzed) == set(simulated) - set(RUN_LABELS)


class _FakeCollector:
    """The collector's stores without DDS: raw serialized states, decoded stores by stamp."""

    def __init__(self, stamps_ns):
        from rclpy.serialization import serialize_message
        from std_msgs.msg import Float64MultiArray, MultiArrayDimension
        self.raw = {'odom': [], 'kin': [], 'dyn': []}
        for stamp in stamps_ns:
            msg = Float64MultiArray()
            msg.layout.dim = [MultiArrayDimension(
                label=f'x@{stamp // 1_000_000_000}.{stamp % 1_000_000_000:09d}')]
            for key in ('kin', 'dyn'):
                self.raw[key].append(serialize_message(msg))
        self.odom = {s: (0.0,) * 5 for s in stamps_ns}
        self.kin = {s: [] for s in stamps_ns}
        self.dyn = {s: [] for s in stamps_ns}
        self.spins = 0

    def spin(self, seconds):
        self.spins += 1


def test_lockstep_end_is_found_from_the_newest_state(tmp_path, monkeypatch):
    from fsmc_ros.graph import run as launcher
    collector = _FakeCollector([k * 10_000_000 for k in range(301)])  # t_0 .. t_300 at 10 ms
    launcher._wait_lockstep_end(collector, {}, tmp_path, 300, 0.01)
    assert collector.spins == 0
    short = _FakeCollector([k * 10_000_000 for k in range(300)])  # t_300 never comes
    monkeypatch.setattr(launcher, 'LOCKSTEP_STALL', 0.2)
    with pytest.raises(GraphError, match=r'stalled at t = 2\.99 s of 3 s'):
        launcher._wait_lockstep_end(short, {}, tmp_path, 300, 0.01)
    assert short.spins > 0


def test_a_lost_step_is_an_error_not_a_nan():
    from fsmc_ros.graph import run as launcher
    stamps = [k * 10_000_000 for k in range(301)]
    launcher._check_lockstep_complete(_FakeCollector(stamps), 300, 0.01)
    for store in ('odom', 'kin', 'dyn'):
        collector = _FakeCollector(stamps)
        del getattr(collector, store)[stamps[123]]
        with pytest.raises(GraphError, match=r'1 of 301 steps not received, first at '
                                             r't = 1\.23 s'):
            launcher._check_lockstep_complete(collector, 300, 0.01)


class _FakeRecorderReports(_FakeCollector):
    """A collector whose recorder reports the same per-topic counts on every spin."""

    def __init__(self, stamps_ns, counts):
        super().__init__(stamps_ns)
        self.counts = counts
        self.recorder_counts = []

    def recorder_reports(self, start=0):
        return [self.counts] * (len(self.recorder_counts) - start)

    def spin(self, seconds):
        super().spin(seconds)
        self.recorder_counts.append(self.counts)


def test_recorder_wait_ends_when_complete_and_fails_fast_on_a_lost_message(tmp_path,
                                                                           monkeypatch):
    from fsmc_ros.graph import plan, run as launcher
    stamps = [k * 10_000_000 for k in range(301)]
    full = {topic: 301 for topic in plan.PER_STEP_TOPICS}
    done = _FakeRecorderReports(stamps, full)
    launcher._wait_recorder(done, {}, tmp_path, 300)
    assert done.spins == 2   # returns on the second equal report
    monkeypatch.setattr(launcher, 'LOCKSTEP_STALL', 0.2)
    lost = _FakeRecorderReports(stamps, dict(full, **{'/odom': 300}))
    with pytest.raises(GraphError, match=r'/odom 300 of 301'):
        launcher._wait_recorder(lost, {}, tmp_path, 300)   # budget 33 s: the stall ends it


def test_matched_subscribers_come_from_the_newest_report_and_expectations_count_all():
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from fsmc_ros.graph import collector as graph_collector, plan

    def report(name, **counts):
        values = [KeyValue(key='mode', value='lockstep')] + [
            KeyValue(key=f'{topic} subscribers', value=str(n)) for topic, n in counts.items()]
        return DiagnosticArray(status=[DiagnosticStatus(name=name, values=values)])

    class Graph:
        diagnostics = [report('kinematic_controller', **{'/cmd_vel': 1}),
                       report('recorder', **{'/cmd_vel': 9}),
                       report('kinematic_controller', **{'/cmd_vel': 2})]

    matched = graph_collector.Collector.matched(Graph())
    assert matched == {'kinematic_controller': {'/cmd_vel': 2}}   # the newest report wins
    need = plan.expected_subscribers('lockstep', record=True)
    assert need[('kinematic_controller', '/cmd_vel')] == 2
    # the recorder twice (a recorded topic, its sim time): the other nodes follow /odom
    assert need[('simulated_plant', '/clock')] == 2
    assert need[('simulated_plant', '/odom')] == 5   # the generator's ticks, 2 controllers,
    #                                                  bringup, the recorder
    assert ('simulated_plant', '/clock') not in plan.expected_subscribers('lockstep', False)
    assert ('simulated_plant', '/clock') not in plan.expected_subscribers('realtime', False)
    # a lockstep step: /odom to 4 readers, /reference, /cmd_vel, the torques, both states
    assert plan.lockstep_deliveries(load_config(None)) == 9


def test_a_recorder_report_of_lost_messages_fails_the_run():
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from fsmc_ros.graph import collector as graph_collector

    def report(**values):
        return DiagnosticArray(status=[DiagnosticStatus(name='recorder', values=[
            KeyValue(key=k, value=str(v)) for k, v in values.items()])])

    class Graph:
        recorder_counts = [report(**{'/odom messages': 10})]

    assert graph_collector.Collector.recorder_reports(Graph()) == [{'/odom': 10}]
    Graph.recorder_counts.append(report(**{'/odom messages': 12, '/odom lost': 3}))
    with pytest.raises(GraphError, match='lost by the middleware: /odom 3'):
        graph_collector.Collector.recorder_reports(Graph(), 1)


def test_the_run_waits_for_the_recorder_to_match_each_recorded_publisher():
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from fsmc_ros.graph import collector as graph_collector

    def report(**values):
        return DiagnosticArray(status=[DiagnosticStatus(name='recorder', values=[
            KeyValue(key=k, value=str(v)) for k, v in values.items()])])

    class Graph:
        recorder_counts = []

        def resolve(self, topic):
            return '/robot1' + topic

    topics = ('/odom', '/reference')
    unmatched = graph_collector.Collector.recorder_unmatched
    assert unmatched(Graph(), topics) == ['/odom', '/reference']   # no report yet
    Graph.recorder_counts.append(report(**{'/robot1/odom publishers': 1,
                                           '/robot1/reference publishers': 0}))
    assert unmatched(Graph(), topics) == ['/reference']
    Graph.recorder_counts.append(report(**{'/robot1/odom publishers': 1}))
    assert unmatched(Graph(), topics) == ['/reference']   # not reported: not subscribed yet
    Graph.recorder_counts.append(report(**{'/robot1/odom publishers': 1,
                                           '/robot1/reference publishers': 2}))
    assert unmatched(Graph(), topics) == []


def test_long_run_step_rates_leave_out_the_samples_after_the_last_step():
    from reliability_harness import LongRun, Sample

    def sample(wall_s, steps):
        return Sample(wall_s, steps, steps, {}, {}, 0)

    run = LongRun(None, [sample(0, 0), sample(5, 100), sample(10, 300), sample(15, 500),
                         sample(20, 500), sample(25, 500)])
    assert run.step_rates() == [40.0, 40.0]   # not ..., 0.0, 0.0 while bringup stops


def test_two_namespaced_lockstep_graphs_share_a_domain_and_both_equal_sim():
    """Two graphs at once in one domain, /robot1 and /robot2: neither sees the other."""
    import os
    scenario = ['--reference', 'consistent', '--duration', '0.5', '--dt', '0.01', '--json']
    env = dict(os.environ, ROS_DOMAIN_ID='166')
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    procs = {ns: subprocess.Popen(
        [sys.executable, '-m', 'fsmc_ros.cli', 'bringup', '--mode', 'lockstep', *scenario,
         '--controller', law, '--namespace', ns], stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, env=env)
        for ns, law in (('/robot1', 'paper'), ('/robot2', 'coupled'))}
    outs = {}
    for ns, proc in procs.items():
        try:
            out, err = proc.communicate(timeout=240)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode == 0, (ns, err)
        outs[ns] = json.loads(out)
    for ns, law in (('/robot1', 'paper'), ('/robot2', 'coupled')):
        offline = simulate(load_config(None, {
            'scenario.reference': 'consistent', 'scenario.duration': 0.5,
            'scenario.dt': 0.01, 'kinematic.law': law})).metrics()
        assert outs[ns]['samples'] == 51, ns
        for key in ('mean_abs_xe', 'mean_abs_ye', 'mean_abs_theta_e', 'final_position_error'):
            assert outs[ns][key] == pytest.approx(offline[key], abs=1e-9), (ns, key)
    # the two laws differ, so a graph that had read the other's topics could not match both
    assert outs['/robot1']['mean_abs_xe'] != pytest.approx(outs['/robot2']['mean_abs_xe'])


def test_namespace_argument_is_checked():
    from fsmc_ros.cli import main
    assert main(['bringup', '--namespace', '1robot']) == 2


def test_cpu_seconds_counts_the_work_of_each_process_and_leaves_out_the_unreadable():
    import subprocess
    import sys
    from fsmc_ros.graph.processes import cpu_seconds
    busy = subprocess.Popen([sys.executable, '-c', 'sum(i * i for i in range(3_000_000));'
                             'print("done", flush=True); import time; time.sleep(30)'],
                            stdout=subprocess.PIPE, text=True)
    idle = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(30)'])

    class Gone:
        pid = 2 ** 22 + 1   # above Linux's largest pid: no /proc entry to read

    try:
        assert busy.stdout.readline().strip() == 'done'   # its work is done (not timed)
        cpu = cpu_seconds({'busy': busy, 'idle': idle, 'gone': Gone()})
        assert set(cpu) == {'bringup', 'busy', 'idle'}
        # 3 million squares take far more than the 10 ms tick; an idle sleep a fraction
        assert cpu['busy'] > 0.05 and cpu['busy'] > 2 * cpu['idle']
        assert cpu['bringup'] > 0.0
    finally:
        for p in (busy, idle):
            p.kill()
            p.wait()
