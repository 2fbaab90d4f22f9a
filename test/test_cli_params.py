"""
``-p NAME:=VALUE`` on every command that reads a configuration: the override takes effect.

One parser for all (``commands/report.py``): each command is run with ``-p`` and checked
against what the parameter must change (a run's metrics, a file written, what a bag's
analysis or replay shows), and every command refuses a bad ``-p`` with one line, exit 2.
"""

import json
import math
import os
import struct
import subprocess
import sys
import time

import pytest

from conftest import foxglove_connect, replay_over_foxglove
from fsmc_ros.cli import main
from fsmc_ros.core.config import load_config
from fsmc_ros.core.simulation import simulate

DOMAIN_ID = 187   # fsmc bringup's graph in this module
FAST = ['--dt', '0.01']


def _json(capsys, *argv):
    """Run ``fsmc ARGV --json`` in this process; return its JSON and its stderr."""
    capsys.readouterr()
    assert main([*argv, '--json']) == 0, capsys.readouterr().err
    out, err = capsys.readouterr()
    return json.loads(out), err


@pytest.fixture(scope='module')
def sim_bag(tmp_path_factory):
    """A 3 s ``fsmc sim --out`` bag recorded with scenario.threshold 0.1 (its run's Config)."""
    bag = tmp_path_factory.mktemp('params') / 'sim_bag'
    assert main(['sim', '--reference', 'consistent', '--duration', '3', '--threshold', '0.1',
                 '--out', str(bag), '--json']) == 0
    return bag


@pytest.fixture(scope='module')
def excitation_bag(tmp_path_factory):
    """An identification bag of a skid steer turning at 0.55 of its command (sim -p, too)."""
    bag = tmp_path_factory.mktemp('params') / 'excite'
    assert main(['sim', '--config', 'real_base.yaml', '-p', 'base.odometry:=truth', '-p',
                 'base.omega_gain:=0.55', '-p', 'scenario.duration:=20', '--excite', '1',
                 '--out', str(bag)]) == 0
    return bag


def test_table1_sets_p_in_every_row(capsys):
    argv = ['table1', '--reference', 'consistent', *FAST]
    before, _ = _json(capsys, *argv)
    after, _ = _json(capsys, *argv, '-p', 'kinematic.k:=5')
    rows = after['consistent']
    assert set(rows) == set(before['consistent']) == {'circle', 'specific', 'sine'}
    for name, row in rows.items():
        assert row['mean_abs_xe'] != before['consistent'][name]['mean_abs_xe'], name
    # each row is that scenario of fsmc sim with the same -p
    sim, _ = _json(capsys, 'sim', '--trajectory', 'circle', '--reference', 'consistent', *FAST,
                   '-p', 'kinematic.k:=5')
    assert rows['circle']['mean_abs_xe'] == sim['mean_abs_xe']


def test_analyze_sets_p_over_the_bags_recorded_config(sim_bag, capsys):
    recorded, err = _json(capsys, 'analyze', str(sim_bag))
    assert recorded['threshold_m'] == 0.1 and 'overridden' not in err
    wider, err = _json(capsys, 'analyze', str(sim_bag), '-p', 'scenario.threshold:=0.3')
    assert wider['threshold_m'] == 0.3
    assert 'overridden by -p scenario.threshold:=0.3' in err
    assert wider['convergence_time_before_s'] < recorded['convergence_time_before_s']
    # over the bag's record, not over the defaults (whose threshold is 0.05)
    other, _ = _json(capsys, 'analyze', str(sim_bag), '-p', 'kinematic.k:=5')
    assert other['threshold_m'] == 0.1


def test_identify_sets_p_over_the_config_the_fit_starts_from(excitation_bag, tmp_path,
                                                             capsys):
    out = tmp_path / 'identified.yaml'
    capsys.readouterr()
    assert main(['identify', str(excitation_bag), '-p', 'kinematic.law:=offset_ism', '-p',
                 'limits.v_max:=0.45', '--out', str(out)]) == 0
    text = capsys.readouterr().out
    assert ("config from the bag's fsmc_ros metadata record with -p kinematic.law:=offset_ism "
            '-p limits.v_max:=0.45') in text
    identified = load_config(out)
    # the fit is the bag's base; the rest of the file is the recorded config with the -p
    assert identified.base.omega_gain == pytest.approx(0.55, rel=1e-3)
    assert identified.base.odometry == 'truth'
    assert identified.kinematic.law == 'offset_ism' and identified.limits.v_max == 0.45
    # what the fit keeps from the config: wheel odometry cannot see the turn gain
    got, err = _json(capsys, 'identify', str(excitation_bag), '-p', 'base.odometry:=encoders')
    assert 'omega_gain' in got['not_identifiable'] and 'wheel odometry' in err


@pytest.mark.graph
def test_bringup_runs_the_graph_with_p():
    argv = ['bringup', '--mode', 'lockstep', '--duration', '0.2', *FAST, '-p',
            'kinematic.k:=5', '--json']
    out = subprocess.run([sys.executable, '-m', 'fsmc_ros.cli', *argv], capture_output=True,
                         text=True, timeout=180,
                         env=dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID)))
    assert out.returncode == 0, out.stderr
    metrics = json.loads(out.stdout)
    scenario = {'scenario.duration': 0.2, 'scenario.dt': 0.01}
    offline = simulate(load_config(None, dict(scenario, **{'kinematic.k': 5.0}))).metrics()
    default = simulate(load_config(None, scenario)).metrics()
    # the nodes ran with k = 5: lockstep equals the offline run of k = 5, not of k = 30
    assert metrics['mean_abs_xe'] == pytest.approx(offline['mean_abs_xe'], abs=1e-9)
    assert abs(offline['mean_abs_xe'] - default['mean_abs_xe']) > 0.05


async def _limits(port, timeout=60.0):
    """Subscribe to the replay's /live_view/limits over Foxglove WebSocket; return one."""
    ws = await foxglove_connect(port, time.monotonic() + timeout, 'the replay')
    try:
        channels = {}
        while '/live_view/limits' not in channels:
            op = json.loads(await ws.recv())
            if op['op'] == 'advertise':
                channels.update({c['topic']: c for c in op['channels']})
        await ws.send(json.dumps({'op': 'subscribe', 'subscriptions': [
            {'id': 7, 'channelId': channels['/live_view/limits']['id']}]}))
        while True:
            msg = await ws.recv()
            if isinstance(msg, bytes) and msg[0] == 0x01:   # message data
                assert struct.unpack_from('<I', msg, 1)[0] == 7
                return json.loads(msg[13:])
    finally:
        await ws.close()


def _replay_limits(bag, *params):
    """The limit lines ``fsmc replay BAG --foxglove ... [-p ...]`` serves."""
    pytest.importorskip('websockets')
    limits, code, err = replay_over_foxglove(bag, _limits, *params, timeout=90.0)
    assert code == 0, err
    return limits


def test_replay_foxglove_draws_the_limits_set_by_p(sim_bag):
    recorded = load_config(None).limits
    assert math.isinf(recorded.v_max) and math.isinf(recorded.omega_max)
    assert _replay_limits(sim_bag)['v_max'] is None   # unlimited: no line
    limits = _replay_limits(sim_bag, '-p', 'limits.v_max:=0.25')
    assert limits['v_max'] == 0.25 and limits['v_min'] == -0.25
    assert limits['omega_max'] is None


def test_compare_path_runs_with_p(tmp_path, capsys):
    """``fsmc compare --path`` took -p and dropped it."""
    route = tmp_path / 'route.csv'
    route.write_text('x,y\n0,0\n1,0\n1.5,0.5\n')
    argv = ['compare', '--path', str(route), '--laws', 'kanayama']
    before, _ = _json(capsys, *argv)
    after, _ = _json(capsys, *argv, '-p', 'kinematic.k_y:=2')
    assert (after['laws']['kanayama']['max_cross_track_error']
            != before['laws']['kanayama']['max_cross_track_error'])


def _commands(sim_bag, excitation_bag):
    """Every command that reads a configuration, as run in these tests."""
    return {'sim': ['sim'], 'table1': ['table1'], 'bringup': ['bringup'],
            'compare': ['compare'], 'study': ['study'],
            'tune': ['tune', '--config', 'real_base.yaml'],
            'identify': ['identify', str(excitation_bag)],
            'analyze': ['analyze', str(sim_bag)],
            'replay': ['replay', str(sim_bag), '--foxglove', '127.0.0.1:0']}


@pytest.mark.parametrize('bad, message', [
    ('kinematic.k', '-p kinematic.k: expected NAME:=VALUE'),
    ('kinematic.kk:=3', '-p kinematic.kk:=3: unknown parameter kinematic.kk'),
    ('kinematic.k:=-1', '-p: kinematic.k = -1: out of range'),
    ('kinematic.k:=[1,', '-p kinematic.k:=[1,: malformed YAML'),
])
def test_a_bad_p_is_one_line_and_exit_2_on_every_command(sim_bag, excitation_bag, bad,
                                                         message, capsys):
    for name, argv in _commands(sim_bag, excitation_bag).items():
        capsys.readouterr()
        assert main([*argv, '-p', bad]) == 2, name
        err = capsys.readouterr().err
        assert err.count('\n') == 1 and err.startswith('fsmc: error: '), (name, err)
        assert message in err, (name, err)


def test_what_a_command_sets_itself_is_refused_with_the_way_to_set_it(sim_bag, capsys):
    for argv, words in ((['table1', '-p', 'scenario.trajectory:=line'], 'in each row'),
                        (['compare', '-p', 'kinematic.law:=paper'], '--laws'),
                        (['replay', str(sim_bag), '-p', 'limits.v_max:=1'], '--foxglove')):
        capsys.readouterr()
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.count('\n') == 1 and err.startswith('fsmc: error: -p') and words in err
