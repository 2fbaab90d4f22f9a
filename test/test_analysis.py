"""``fsmc sim --out`` and ``fsmc analyze``: one code path from a run to its metrics."""

import json

import pytest

from fsmc_ros import topics as tp
from fsmc_ros.bag import BagWriter, cdr
from fsmc_ros.cli import main
from fsmc_ros.commands.report import RUN_LABELS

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


def test_a_bag_carries_its_run_config(tmp_path, capsys):
    """fsmc sim --out records its Config; analyze uses its window and threshold."""
    from fsmc_ros.bag import BagReader
    from fsmc_ros.bag.runconfig import bag_config
    conf = tmp_path / 'custom.yaml'
    conf.write_text('scenario: {reference: consistent, duration: 6.0, dt: 0.002, '
                    'threshold: 0.2}\n'
                    'disturbance: {dv: {start: 2.0, end: 3.0}, domega: {start: 2.0, '
                    'end: 3.0}}\nkinematic: {law: kanayama}\n')
    out = tmp_path / 'run'
    assert main(['sim', '--config', str(conf), '--json', '--out', str(out)]) == 0
    sim = json.loads(capsys.readouterr().out)
    assert sim['threshold_m'] == 0.2 and sim['disturbance_start_s'] == 2.0
    with BagReader(out) as reader:
        config = bag_config(reader)
        record = reader.metadata_record('fsmc_ros')
    assert record['law'] == 'kanayama' and record['reference'] == 'consistent'
    assert record['package_version'] and config.scenario.threshold == 0.2
    from fsmc_ros.core.config import load_config
    assert config == load_config(conf) and config.disturbance.window()[0] == 2.0
    assert main(['analyze', str(out), '--json']) == 0
    captured = capsys.readouterr()
    ana = json.loads(captured.out)
    assert captured.err == f"config of {out}: the bag's fsmc_ros metadata record\n"
    assert set(ana) == set(sim) - set(RUN_LABELS) - {'bag'}
    for key in KEYS + ('threshold_m', 'disturbance_start_s'):
        assert ana[key] == pytest.approx(sim[key], rel=1e-9, abs=1e-9) \
            if sim[key] is not None else ana[key] is None, key
    # --config overrides only what its file sets: the threshold here, not the window
    over = tmp_path / 'threshold.yaml'
    over.write_text('scenario: {threshold: 0.5}\n')
    assert main(['analyze', str(out), '--json', '--config', str(over)]) == 0
    captured = capsys.readouterr()
    ana = json.loads(captured.out)
    assert ana['threshold_m'] == 0.5 and ana['disturbance_start_s'] == 2.0
    assert f'overridden by {over}' in captured.err
    # the text output says where the configuration came from
    assert main(['analyze', str(out)]) == 0
    assert "config of " in capsys.readouterr().out


def test_a_bag_without_a_run_config_is_analysed_with_the_defaults(tmp_path, capsys):
    bag = tmp_path / 'plain'
    with BagWriter(bag) as w:
        for name in (tp.ODOM, tp.REFERENCE):
            w.add_topic(name, tp.TYPES[name])
        for k in range(5):
            ns = k * 10**8
            odom = cdr.zero_message(tp.TYPES[tp.ODOM])
            odom['header']['stamp'] = {'sec': 0, 'nanosec': ns}
            odom['pose']['pose']['orientation']['w'] = 1.0
            for name in (tp.ODOM, tp.REFERENCE):
                w.write(name, cdr.encode(tp.TYPES[name], odom), ns)
    assert main(['analyze', str(bag)]) == 0
    out = capsys.readouterr().out
    assert 'the defaults (the bag records no run configuration)' in out
    assert main(['analyze', str(bag), '--json']) == 0
    ana = json.loads(capsys.readouterr().out)
    assert ana['threshold_m'] == 0.05 and ana['disturbance_start_s'] == 4.0
