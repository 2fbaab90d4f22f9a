"""
A robot's log: a bag with the base's topic names (``mcap_ros2.writer``, the bag writer).

The bag holds what ``ros2 bag record`` keeps on a velocity-controlled base running the
package's trajectory generator and kinematic controller: ``/reference``,
``/diff_drive_controller/odom`` and ``/diff_drive_controller/cmd_vel`` (no torques, no
controller state), plus topics the analysis ignores. The signals are those of an
``fsmc sim`` run; ``fsmc analyze --remap`` must give that run's metrics.
"""

import contextlib
import io
import json
import math

import numpy as np
import pytest

from fsmc_ros import cli
from fsmc_ros.bag import BagReader
from fsmc_ros.bag.msgdefs import schema_text
from fsmc_ros.core.config import load_config
from fsmc_ros.core.metrics import DEFINITIONS
from fsmc_ros.core.simulation import simulate
import mcap_ros2.writer

OVERRIDES = {'scenario.reference': 'consistent', 'scenario.duration': 6.0,
             'scenario.dt': 0.002}
TORQUE_KEYS = ('max_abs_tau', 'control_effort', 'tv_rate_tau', 'hf_share_tau')
ODOM = '/diff_drive_controller/odom'
CMD = '/diff_drive_controller/cmd_vel'
REMAP = ['--remap', f'/odom:={ODOM}', '--remap', f'/cmd_vel:={CMD}']


def run_main(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def _stamp(ns):
    return {'sec': ns // 10**9, 'nanosec': ns % 10**9}


def _odometry(ns, x, y, yaw, v, omega, child):
    return {'header': {'stamp': _stamp(ns), 'frame_id': 'odom'}, 'child_frame_id': child,
            'pose': {'pose': {'position': {'x': x, 'y': y, 'z': 0.0},
                              'orientation': {'x': 0.0, 'y': 0.0, 'z': math.sin(yaw / 2),
                                              'w': math.cos(yaw / 2)}},
                     'covariance': [0.0] * 36},
            'twist': {'twist': {'linear': {'x': v, 'y': 0.0, 'z': 0.0},
                                'angular': {'x': 0.0, 'y': 0.0, 'z': omega}},
                      'covariance': [0.0] * 36}}


def write_robot_bag(path, data, t0_ns, stamped):
    """Write the sim's signals under the base's topic names, plus ignored topics."""
    with open(path, 'wb') as stream:
        writer = mcap_ros2.writer.Writer(stream)
        schemas = {name: writer.register_msgdef(name, schema_text(name)) for name in (
            'nav_msgs/msg/Odometry', 'geometry_msgs/msg/TwistStamped',
            'geometry_msgs/msg/Twist', 'std_msgs/msg/String')}
        cmd_type = 'geometry_msgs/msg/TwistStamped' if stamped else 'geometry_msgs/msg/Twist'
        for k in range(len(data['t'])):
            ns = t0_ns + int(round(data['t'][k] * 1e9))
            for topic, name, msg in (
                    ('/reference', 'nav_msgs/msg/Odometry',
                     _odometry(ns, data['x_r'][k], data['y_r'][k], data['theta_r'][k],
                               data['v_r'][k], data['omega_r'][k], 'reference')),
                    (ODOM, 'nav_msgs/msg/Odometry',
                     _odometry(ns, data['x'][k], data['y'][k], data['theta'][k],
                               data['v'][k], data['omega'][k], 'base_link'))):
                writer.write_message(topic, schemas[name], msg, log_time=ns, publish_time=ns,
                                     sequence=k)
            twist = {'linear': {'x': data['v_c'][k], 'y': 0.0, 'z': 0.0},
                     'angular': {'x': 0.0, 'y': 0.0, 'z': data['omega_c'][k]}}
            cmd = {'header': {'stamp': _stamp(ns), 'frame_id': 'base_link'},
                   'twist': twist} if stamped else twist
            writer.write_message(CMD, schemas[cmd_type], cmd, log_time=ns, publish_time=ns,
                                 sequence=k)
            if k % 100 == 0:
                writer.write_message('/rosout_like', schemas['std_msgs/msg/String'],
                                     {'data': f'step {k}'}, log_time=ns, publish_time=ns)
        writer.finish()


@pytest.fixture(scope='module')
def sim():
    config = load_config(None, OVERRIDES)
    result = simulate(config)
    return result.data, result.metrics()


@pytest.mark.parametrize('stamped,t0_ns,rel', [
    (True, 0, 1e-9),
    # epoch stamps: float64 holds 1.7e9 s to about 2e-7 s, so the times carry ~1e-7 s
    (False, 1_700_000_000 * 10**9, 1e-6)])
def test_remapped_robot_log_gives_the_sim_metrics(tmp_path, sim, stamped, t0_ns, rel):
    data, expected = sim
    bag = tmp_path / 'robot.mcap'
    write_robot_bag(bag, data, t0_ns, stamped)
    config = tmp_path / 'run.yaml'
    config.write_text('scenario: {reference: consistent, duration: 6.0, dt: 0.002}\n')
    code, out, err = run_main(['analyze', bag, '--json', '--config', config, *REMAP])
    assert code == 0, err
    got = json.loads(out)
    for key in DEFINITIONS:
        if key in TORQUE_KEYS:
            assert got[key] is None, key  # no torques in a velocity base's log
        elif expected[key] is None:
            assert got[key] is None, key
        else:
            assert got[key] == pytest.approx(expected[key], rel=rel, abs=1e-9), key
    assert got['samples'] == expected['samples']


def test_without_remap_the_base_topics_are_named(tmp_path, sim):
    bag = tmp_path / 'robot.mcap'
    write_robot_bag(bag, sim[0], 0, True)
    code, out, err = run_main(['analyze', bag])
    assert code == 2 and err.count('\n') == 1 and 'no /odom topic' in err and '--remap' in err
    code, out, err = run_main(['analyze', bag, '--remap', '/odom:=/nope'])
    assert code == 2 and 'no /nope (for /odom) topic' in err, err
    code, out, err = run_main(['analyze', bag, '--remap', 'odom'])
    assert code == 2 and 'FROM:=TO' in err, err


def test_figures_without_their_topics_are_skipped_with_one_line(tmp_path, sim):
    bag = tmp_path / 'robot.mcap'
    write_robot_bag(bag, sim[0], 0, False)
    code, out, err = run_main(['analyze', bag, *REMAP, '--plots', tmp_path / 'figs'])
    assert code == 0, err
    lines = out.splitlines()
    assert 'skipped fig10_torques: needs /wheel_torques or /dynamic_controller/state, ' \
        'not in the bag' in lines
    assert any(line.startswith('skipped sliding_s2_g_hat: ') for line in lines)
    assert (tmp_path / 'figs' / 'fig06_commands.png').exists()
    assert (tmp_path / 'figs' / 'fig08_position_errors.png').exists()
    assert not (tmp_path / 'figs' / 'fig10_torques.png').exists()
    assert 'config of' in out and 'the defaults (the bag records no run configuration)' in out


def test_recomputed_errors_equal_the_recorded_state(tmp_path):
    """Where /kinematic_controller/state exists, eq. (8) from /odom + /reference equals it."""
    from fsmc_ros.analysis.run import load_run
    bag = tmp_path / 'sim'
    code, _, err = run_main(['sim', '--duration', '1', '--dt', '0.01', '--out', bag])
    assert code == 0, err
    run = load_run(bag)
    state = run.extra['kinematic']
    for key in ('x_e', 'y_e', 'theta_e'):
        assert state[key] == pytest.approx(run.series[key], abs=1e-12), key
    with BagReader(bag) as reader:
        assert reader.metadata_record('fsmc_ros')['law'] == 'paper'


def write_realtime_log(path, data, every, latency_ns):
    """
    Write a realtime run as the recorder logs it, with the base's topic names.

    The package's bag writer; wall-clock stamps; the controller answers every ``every``-th
    /odom and stamps its TwistStamped with its own clock, ``latency_ns`` after the /odom.
    """
    from fsmc_ros.bag import cdr
    from fsmc_ros.bag.simbag import _odometry
    from fsmc_ros.bag.writer import BagWriter
    odom_type, cmd_type = 'nav_msgs/msg/Odometry', 'geometry_msgs/msg/TwistStamped'
    t0_ns = 1_700_000_000 * 10**9
    with BagWriter(path) as bag:
        for topic, type_name in (('/reference', odom_type), (ODOM, odom_type),
                                 (CMD, cmd_type)):
            bag.add_topic(topic, type_name)
        for k in range(len(data['t'])):
            ns = t0_ns + int(round(data['t'][k] * 1e9))
            bag.write('/reference', cdr.encode(odom_type, _odometry(
                ns, data['x_r'][k], data['y_r'][k], data['theta_r'][k], data['v_r'][k],
                data['omega_r'][k])), ns, ns)
            bag.write(ODOM, cdr.encode(odom_type, _odometry(
                ns, data['x'][k], data['y'][k], data['theta'][k], data['v'][k],
                data['omega'][k])), ns, ns)
            if k % every == 0:
                sent = ns + latency_ns
                twist = {'linear': {'x': data['v_c'][k], 'y': 0.0, 'z': 0.0},
                         'angular': {'x': 0.0, 'y': 0.0, 'z': data['omega_c'][k]}}
                cmd = {'header': {'stamp': _stamp(sent), 'frame_id': 'base_link'},
                       'twist': twist}
                bag.write(CMD, cdr.encode(cmd_type, cmd), sent, sent)


@pytest.mark.parametrize('every', [1, 2])
def test_realtime_commands_on_their_own_clock_give_the_command_metrics(tmp_path, sim, every):
    """
    Commands stamped 0.7 ms after the /odom they answer are held at the odometry times.

    At odometry sample k the command in force is the last one sent before it: that of
    sample j = the largest multiple of ``every`` below k (j = 0 at k = 0, before any
    command the first one).
    """
    from fsmc_ros.core.metrics import high_frequency_share, total_variation_rate
    data, _ = sim
    bag = tmp_path / 'realtime'
    write_realtime_log(bag, data, every, 700_000)
    code, out, err = run_main(['analyze', bag, '--json', *REMAP])
    assert code == 0, err
    got = json.loads(out)
    k = np.arange(len(data['t']))
    held = np.where(k == 0, 0, every * ((k - 1) // every))
    t = data['t'] - data['t'][0]
    for name, key in (('v_c', 'v_c'), ('omega_c', 'omega_c')):
        u = data[name][held]
        assert got[f'max_abs_{key}'] == pytest.approx(np.max(np.abs(u)), rel=1e-12)
        assert got[f'tv_rate_{key}'] == pytest.approx(total_variation_rate(t, u), rel=1e-6)
        assert got[f'hf_share_{key}'] == pytest.approx(high_frequency_share(t, u), rel=1e-6)
    for key in TORQUE_KEYS:
        assert got[key] is None, key  # no torques in a velocity base's log
