"""The study is reproducible from its seed; compare and study commands produce their outputs."""

import argparse
import csv
import json

import numpy as np
import pytest

from fsmc_ros.commands import study as study_commands
from fsmc_ros.studies.study import draw_samples, run_study, run_success, write_study
from fsmc_ros.core.config import load_config
from fsmc_ros.core.params import LAWS

SMALL = dict(runs=4, duration=0.4, dt=0.002, laws=('coupled', 'kanayama'), progress=False)


def test_same_seed_same_study_and_other_seed_other_samples():
    a = run_study(seed=3, jobs=1, **SMALL)
    b = run_study(seed=3, jobs=2, **SMALL)  # worker processes give the same numbers
    assert a.metrics == b.metrics
    for law in a.success:
        assert np.array_equal(a.success[law], b.success[law])
    base = load_config()
    s3, s4 = draw_samples(4, 3, base), draw_samples(4, 4, base)
    assert np.array_equal(s3.spec.initial_error, draw_samples(4, 3, base).spec.initial_error)
    assert not np.array_equal(s3.spec.initial_error, s4.spec.initial_error)
    r = draw_samples(200, 0, base)
    assert np.all(np.abs(r.spec.mass_scale - 1.0) <= 0.5)
    assert np.abs(r.spec.mass_scale - 1.0).max() > 0.45  # mismatch reaches about +-50 %


def test_success_definition():
    ok = {'convergence_time_before_s': 1.0, 'convergence_time_after_s': 5.5}
    assert run_success(ok, (4.0, 5.0), 1.0)
    assert not run_success(dict(ok, convergence_time_after_s=6.5), (4.0, 5.0), 1.0)
    assert not run_success(dict(ok, convergence_time_before_s=None), (4.0, 5.0), 1.0)
    assert not run_success(dict(ok, convergence_time_after_s=None), (4.0, 5.0), 1.0)


def test_write_study_files(tmp_path):
    result = run_study(seed=1, jobs=1, **SMALL)
    paths = write_study(result, tmp_path)
    names = {p.name for p in paths}
    assert names == {'runs.csv', 'summary.json', 'boxplots.png', 'success_map.png'}
    rows = list(csv.DictReader(open(tmp_path / 'runs.csv')))
    assert len(rows) == 2 * 4 and {'success', 'mean_abs_xe', 'mass_scale'} <= set(rows[0])
    summary = json.loads((tmp_path / 'summary.json').read_text())
    assert set(summary['laws']) == {'coupled', 'kanayama'}
    assert 0.0 <= summary['laws']['coupled']['success_rate'] <= 1.0


def _parser():
    p = argparse.ArgumentParser()
    study_commands.add_parsers(p.add_subparsers(dest='command'))
    return p


def test_compare_command_json_and_plots(tmp_path, capsys):
    cfg = tmp_path / 'short.yaml'
    cfg.write_text('scenario:\n  duration: 0.5\n')
    args = _parser().parse_args(['compare', '--trajectory', 'line', '--config', str(cfg),
                                 '--json', '--plots', str(tmp_path / 'fig')])
    assert args.func(args) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report['laws']) == set(LAWS)
    assert 'tv_rate_tau' in report['laws']['coupled']
    assert len(report['plots']) == 4 and all((tmp_path / 'fig').glob('*.png'))


def test_study_command_rejects_bad_runs():
    args = _parser().parse_args(['study', '--runs', '0'])
    with pytest.raises(study_commands.UsageError, match='--runs'):
        args.func(args)


def test_study_chunks_equal_one_batch_per_law():
    # The study runs chunks of runs with every law (shared odometry noise, disturbance
    # values evaluated by the first law and replayed by the others, one block of series at
    # a time); its metrics are those of one batch per law, bit for bit. The disturbances
    # (sine, step, noise) fall inside the runs.
    from fsmc_ros.core.batch import METRIC_SIGNALS, simulate_batch
    from fsmc_ros.studies.study import StudyRanges
    ranges = StudyRanges(start=(0.1, 0.4), length=(0.2, 0.5))
    result = run_study(runs=70, seed=5, jobs=2, duration=1.0, ranges=ranges,
                       laws=('paper', 'smc_sign', 'coupled'), progress=False)
    assert set(result.samples.columns['disturbance_shape']) == {'sine', 'step', 'noise'}
    base = load_config().with_values(scenario__duration=1.0, scenario__dt=0.001,
                                     scenario__trajectory='sine',
                                     scenario__reference='consistent')
    for law in ('paper', 'smc_sign', 'coupled'):
        batch = simulate_batch(base.with_values(kinematic__law=law), result.samples.spec,
                               record=METRIC_SIGNALS, threads=1).metrics()
        assert result.metrics[law] == batch
