"""Routes in the commands: sim --out and analyze (a path run as a bag), compare, study, errors."""

import json
import subprocess
import sys

import numpy as np
import pytest

from fsmc_ros.analysis.plots import plot_runs
from fsmc_ros.analysis.run import load_run
from fsmc_ros.bag import BagReader
from fsmc_ros import topics as tp

ROUTE = 'x,y,yaw\n0,0,\n1,0,\n1.8,-0.6,\n2.2,-1.6,-1.2\n'
KEYS = ('goal_reached_s', 'final_position_error', 'final_speed', 'final_yaw_error',
        'mean_cross_track_error', 'max_cross_track_error', 'mean_abs_xe', 'mean_abs_ye',
        'mean_abs_theta_e', 'samples')


def _fsmc(*args):
    out = subprocess.run([sys.executable, '-m', 'fsmc_ros.cli', *args], capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


def test_sim_path_out_then_analyze_gives_the_same_path_metrics(tmp_path):
    route, bag = tmp_path / 'route.csv', tmp_path / 'bag'
    route.write_text(ROUTE)
    sim = _fsmc('sim', '--path', str(route), '--controller', 'kanayama', '--dt', '0.01',
                '--out', str(bag), '--json')
    assert sim['bag'] == str(bag) and sim['goal_reached_s'] is not None
    with BagReader(bag) as reader:
        for topic in (tp.REFERENCE_PATH, tp.WAYPOINTS, tp.GOAL):
            assert reader.topics[topic].type == tp.TYPES[topic]
            assert reader.topics[topic].count == 1
    analyzed = _fsmc('analyze', str(bag), '--json')
    for key in KEYS:
        assert analyzed[key] == pytest.approx(sim[key], abs=1e-12), key
    # the bag's curve is the dense polyline: its length agrees with the arc length to 1e-4
    assert analyzed['path_length_m'] == pytest.approx(sim['path_length_m'], rel=1e-4)
    assert analyzed['path_duration_s'] == pytest.approx(sim['path_duration_s'], abs=1e-9)
    run = load_run(bag)
    assert run.route.goal_yaw == pytest.approx(-1.2, abs=1e-12)
    np.testing.assert_allclose(run.route.waypoints, [[0, 0], [1, 0], [1.8, -0.6], [2.2, -1.6]])
    files = plot_runs([run], tmp_path / 'plots')
    assert tmp_path / 'plots' / 'fig07_xy_path.png' in files


def test_an_analytic_run_has_no_path_metrics(tmp_path):
    bag = tmp_path / 'bag'
    _fsmc('sim', '--duration', '0.5', '--dt', '0.01', '--out', str(bag), '--json')
    analyzed = _fsmc('analyze', str(bag), '--json')
    assert load_run(bag).route is None
    assert 'goal_reached_s' not in analyzed and 'mean_abs_xe' in analyzed


def test_compare_and_study_follow_the_route_with_each_law(tmp_path):
    route = tmp_path / 'route.csv'
    route.write_text(ROUTE)
    report = _fsmc('compare', '--path', str(route), '--laws', 'coupled', 'kanayama', '--json')
    assert set(report['laws']) == {'coupled', 'kanayama'}
    for m in report['laws'].values():
        assert m['goal_reached_s'] is not None and m['final_position_error'] < 0.05
    summary = _fsmc('study', '--path', str(route), '--runs', '2', '--laws', 'coupled',
                    '--json')
    row = summary['laws']['coupled']
    assert row['runs'] == 2 and 0.0 <= row['success_rate'] <= 1.0
    assert row['successes'] == round(2 * row['success_rate'])
    assert summary['settings']['path'] == str(route)


@pytest.mark.parametrize('command', ['sim', 'bringup', 'compare', 'study'])
def test_a_bad_route_file_is_one_line_and_exit_2(tmp_path, command):
    bad = tmp_path / 'bad.csv'
    bad.write_text('x,y\n0,0\n0,0.0001\n')
    out = subprocess.run([sys.executable, '-m', 'fsmc_ros.cli', command, '--path', str(bad)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [
        f'fsmc: error: {bad}: fewer than two distinct points (points closer than 0.001 m are '
        'one)']
