"""``fsmc sim --out`` and ``fsmc analyze``: one code path from a run to its metrics."""

import json

import pytest

from fsmc_ros import topics as tp
from fsmc_ros.bag import BagWriter, cdr
from fsmc_ros.cli import main

KEYS = ('convergence_time_before_s', 'convergence_time_after_s', 'mean_abs_xe', 'mean_abs_ye',
        'mean_abs_theta_e', 'rms_position_error', 'max_abs_tau', 'control_effort')


@pytest.fixture(scope='module')
def sim_bag(tmp_path_factory):
    out = tmp_path_factory.mktemp('sim') / 'run'
    args = ['sim', '--reference', 'consistent', '--duration', '6', '--dt', '0.002', '--json',
            '--out', str(out)]
    return out, args


def test_analyze_of_a_sim_bag_equals_the_sim(sim_bag, capsys):
    out, args = sim_bag
    assert main(args) == 0
    sim = json.loads(capsys.readouterr().out)
    assert main(['analyze', str(out), '--json']) == 0
    ana = json.loads(capsys.readouterr().out)
    for key in KEYS:
        if sim[key] is None:
            assert ana[key] is None, key
        else:
            assert ana[key] == pytest.approx(sim[key], rel=1e-9, abs=1e-9), key


def test_plots_are_written_and_several_bags_overlay(sim_bag, tmp_path, capsys):
    out, _ = sim_bag
    if not out.exists():
        assert main(sim_bag[1]) == 0
    figs = tmp_path / 'figs'
    assert main(['analyze', str(out), str(out), '--plots', str(figs)]) == 0
    text = capsys.readouterr().out
    assert 'mean_abs_xe' in text
    names = {p.name for p in figs.iterdir()}
    for stem in ('fig06_commands', 'fig07_xy_path', 'fig08_position_errors',
                 'fig09_heading_error', 'fig10_torques', 'fig11_velocity_errors',
                 'sliding_s2_g_hat'):
        assert f'{stem}.png' in names and f'{stem}.pdf' in names
        assert (figs / f'{stem}.png').stat().st_size > 5000


def test_bag_without_the_topics_analysis_needs(tmp_path, capsys):
    bag = tmp_path / 'clock_only'
    with BagWriter(bag) as w:
        w.add_topic(tp.CLOCK, tp.TYPES[tp.CLOCK])
        w.write(tp.CLOCK, cdr.encode(tp.TYPES[tp.CLOCK], {'clock': {'sec': 1, 'nanosec': 0}}),
                1_000_000_000)
    assert main(['analyze', str(bag)]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and '/odom' in err


def test_analyze_missing_path(tmp_path, capsys):
    assert main(['analyze', str(tmp_path / 'nope')]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith('fsmc: error:')
