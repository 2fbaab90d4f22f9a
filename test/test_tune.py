"""``fsmc tune``: seeded, within its bounds, a parameter file that loads, one-line errors."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from fsmc_ros.cli import main
from fsmc_ros.core.config import find_config, load_config, values_from_yaml_text
from fsmc_ros.core.discrete import discrete_gain_bound, loop_delay_steps
from fsmc_ros.studies.study import draw_samples, StudyRanges
from fsmc_ros.studies.tune import (combine, cost_scales, gain_bounds, run_terms, TERM_CAP,
                                   tune, TUNED_GAINS)

SMALL = dict(budget=10, runs=6, validation_runs=6, progress=False, jobs=1, duration=0.6)
THOROUGH = dict(SMALL, search='thorough')


@pytest.fixture(scope='module')
def short_base(tmp_path_factory):
    """config/real_base.yaml with 4 s runs (the velocity base tunes over its own duration)."""
    text = find_config('real_base.yaml').read_text(encoding='utf-8')
    assert 'duration: 60.0' in text
    path = tmp_path_factory.mktemp('tune') / 'short_base.yaml'
    path.write_text(text.replace('duration: 60.0', 'duration: 4.0'), encoding='utf-8')
    return path


def test_same_seed_same_gains_other_seed_other_gains():
    config = load_config(None, {'scenario.dt': 0.005})
    a = tune(config, laws=['kanayama'], seed=1, **SMALL).summary()
    b = tune(config, laws=['kanayama'], seed=1, **SMALL).summary()
    c = tune(config, laws=['kanayama'], seed=2, **SMALL).summary()
    assert a['gains'] == b['gains']
    assert a['validation_cost_after'] == b['validation_cost_after']
    assert a['gains'] != c['gains']
    assert set(a['gains']) == set(TUNED_GAINS['kanayama'])
    t = a['laws']['kanayama']
    assert t['evaluations'] <= 10
    # the config's gains are in the first population: training never gets worse
    assert t['training_after']['cost'] <= t['training_before']['cost']


def test_bounds_respect_parameter_ranges_and_the_discrete_stability_bound():
    config = load_config('real_base.yaml')
    a_max = discrete_gain_bound(loop_delay_steps(config)) / config.scenario.dt
    for law, names in TUNED_GAINS.items():
        bounds = gain_bounds(config.with_values(kinematic__law=law), law)
        assert [b[0] for b in bounds] == list(names)
        for name, lo, hi in bounds:
            assert 0.0 < lo < hi, (law, name)
            if name in ('k', 'alpha', 'beta', 'k_x'):
                assert hi <= a_max * (1 + 1e-12), (law, name)
    # at 1 kHz with no delay the paper's k = 30 gets a decade either side
    paper = {n: (lo, hi) for n, lo, hi in gain_bounds(load_config(), 'paper')}
    assert paper['k'] == pytest.approx((3.0, 300.0))


def test_cost_counts_a_failing_run_and_caps_its_terms():
    base = load_config('real_base.yaml')  # its 60 s runs at 50 Hz: its gains succeed
    ranges = StudyRanges.for_config(base)
    spec = draw_samples(4, 0, base, ranges).spec
    scales = cost_scales(base, ranges)
    good = run_terms(base, spec, ranges.recovery, scales)
    assert np.all(good[:, 0] == 0.0)
    # gains far too small to converge: every run fails, errors grow
    slow = base.with_values(kinematic__k=1e-3, kinematic__alpha=1e-3, kinematic__beta=1e-3,
                            kinematic__ism_k=1e-3, kinematic__ism_lambda=0.0,
                            kinematic__g_hat_max=0.0)
    bad = run_terms(slow, spec, ranges.recovery, scales)
    assert good.shape == bad.shape == (4, 4)
    assert np.all(bad[:, 0] == 1.0)
    assert np.all((bad >= 0.0) & (bad <= TERM_CAP))
    assert combine(bad)['cost'] > combine(good)['cost']
    assert combine(bad)['failure_rate'] == 1.0


def test_tune_command_writes_a_parameter_file_that_loads(short_base, tmp_path, capsys):
    out = tmp_path / 'tuned.yaml'
    assert main(['tune', '--config', str(short_base), '--budget', '10', '--runs', '4',
                 '--validation-runs', '4', '--seed', '5', '--jobs', '1', '--no-progress',
                 '--json', '--out', str(out)]) == 0
    report = json.loads(capsys.readouterr().out)
    for key in ('validation_cost_before', 'validation_cost_after', 'gains',
                'success_rate_before', 'success_rate_after'):
        assert key in report
    assert all(math.isfinite(v) for v in report['gains'].values())
    tuned = load_config(str(out))
    base = load_config(str(short_base))
    assert tuned.kinematic.law == report['law'] == base.kinematic.law
    for name, value in report['gains'].items():
        assert getattr(tuned.kinematic, name) == value
    assert tuned.plant == base.plant and tuned.limits == base.limits
    assert tuned.base == base.base
    text = out.read_text(encoding='utf-8')
    assert text.splitlines()[0].startswith('# Gains tuned by fsmc tune')
    assert '/**:' in text and 'kinematic_controller:' in text
    # the node sections of the source follow, and none of them overrides a tuned gain
    flat = values_from_yaml_text(text)
    for name, value in report['gains'].items():
        assert flat[f'kinematic.{name}'] == value
    # fsmc sim takes the file as it is
    assert main(['sim', '--config', str(out), '--json']) == 0
    sim = json.loads(capsys.readouterr().out)
    assert sim['controller'] == base.kinematic.law


def test_tune_command_prints_before_and_after(short_base, capsys):
    assert main(['tune', '--config', str(short_base), '--budget', '5', '--runs', '2',
                 '--validation-runs', '3', '--jobs', '1', '--no-progress']) == 0
    out = capsys.readouterr().out
    assert 'Validation: 3 runs' in out
    for row in ('success rate', 'cost J', 'failure rate F', 'chattering C', 'effort U'):
        assert row in out


@pytest.mark.parametrize('args, message', [
    (['--budget', '3'], '--budget = 3'),
    (['--runs', '0'], '--runs'),
    (['--jobs', '0'], '--jobs = 0'),
    (['--seed', '-1'], '--seed = -1'),
    (['--scheduler', 'not-an-address'], '--scheduler'),
    (['--laws', 'nope'], 'invalid choice'),
    (['--search', 'nope'], "--search 'nope': expected one of fast, thorough"),
])
def test_bad_arguments_are_one_line_exit_2(short_base, capsys, args, message):
    assert main(['tune', '--config', str(short_base), *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith('fsmc: error:') and message in err and err.count('\n') == 1


def test_missing_config_and_out_directory(tmp_path, short_base, capsys):
    assert main(['tune', '--config', str(tmp_path / 'none.yaml')]) == 2
    assert 'not found' in capsys.readouterr().err
    assert main(['tune', '--config', str(short_base), '--out', str(tmp_path)]) == 2
    assert 'is a directory' in capsys.readouterr().err
    assert main(['tune']) == 2  # --config is required
    assert Path(tmp_path).is_dir()


def test_several_laws_the_best_on_validation_is_chosen():
    config = load_config(None, {'scenario.dt': 0.005})
    result = tune(config, laws=['paper', 'kanayama'], seed=4, **SMALL)
    after = {law: t.validation_after['cost'] for law, t in result.laws.items()}
    assert set(after) == {'paper', 'kanayama'}
    assert result.best == min(after, key=after.get)
    assert result.config.kinematic.law == result.best
    for name, value in result.laws[result.best].gains.items():
        assert getattr(result.config.kinematic, name) == value


def test_metrics_without_the_spectra_are_the_same_but_the_hf_shares():
    from fsmc_ros.core.simulation import simulate
    run = simulate(load_config(None, {'scenario.duration': 2.0, 'scenario.dt': 0.005}))
    full = run.metrics()
    from fsmc_ros.core.metrics import compute_metrics
    lean = compute_metrics(run.data, run.disturbance_window, 0.05, spectral=False)
    hf = {k for k in full if k.startswith('hf_share_')}
    assert hf and all(lean[k] is None for k in hf)
    assert all(full[k] is not None for k in hf)
    assert {k: v for k, v in lean.items() if k not in hf} == \
        {k: v for k, v in full.items() if k not in hf}


def test_before_is_the_config_as_given_when_another_law_is_tuned():
    config = load_config(None, {'scenario.dt': 0.005})  # law: paper
    other = tune(config, laws=['kanayama'], seed=6, **SMALL).summary()
    own = tune(config, laws=['paper'], seed=6, **SMALL).summary()
    assert other['law_before'] == own['law_before'] == 'paper'
    assert other['law'] == 'kanayama'
    assert other['validation_cost_before'] == own['validation_cost_before']
    assert other['laws']['kanayama']['validation_before']['cost'] != \
        other['validation_cost_before']


def test_the_thorough_search_is_the_first_releases():
    """--search thorough gives the gains of the first release's search, bit for bit."""
    kanayama = tune(load_config(None, {'scenario.dt': 0.005}), laws=['kanayama'], seed=1,
                    **THOROUGH).summary()
    assert kanayama['gains'] == {'k_x': 10.442413530534346, 'k_y': 7.596187809481881,
                                 'k_theta': 53.283501037359905}
    assert kanayama['validation_cost_after'] == 2.9825094192671497
    real = tune(load_config('real_base.yaml', {'scenario.duration': 4.0}), seed=3,
                **dict(THOROUGH, duration=None)).summary()
    assert real['gains'] == {'ism_k': 0.8673756187962507, 'ism_lambda': 1.59877504047755,
                             'ism_offset': 2.1175455101849705, 'k1': 5.369894323577688,
                             'g_hat_max': 0.16779300621363955}
    assert real['validation_cost_after'] == 1.8258775979953275


def test_the_cost_terms_are_those_of_the_full_metrics():
    """run_terms (the cost's own metrics, kept inputs) gives the full metrics' terms."""
    from fsmc_ros.core.batch import batch_inputs, simulate_batch
    from fsmc_ros.core.metrics import COST_INPUTS
    from fsmc_ros.studies.study import run_success
    base = load_config('real_base.yaml', {'scenario.duration': 34.0})
    ranges = StudyRanges.for_config(base)
    spec = draw_samples(6, 2, base, ranges).spec
    scales = cost_scales(base, ranges)
    kept = batch_inputs(base, spec, COST_INPUTS)
    for config in (base, base.with_values(kinematic__ism_k=0.2, kinematic__ism_lambda=3.0)):
        result = simulate_batch(config, spec, threads=1)
        full = result.metrics(spectral=False)
        terms = run_terms(config, spec, ranges.recovery, scales)
        assert np.array_equal(terms, run_terms(config, spec, ranges.recovery, scales, kept))
        for i, (m, w) in enumerate(zip(full, result.windows())):
            fail = m['diverged'] or not run_success(m, w, ranges.recovery)
            error = (m['mean_abs_xe'] / scales.position + m['mean_abs_ye'] / scales.position
                     + m['mean_abs_theta_e'] / scales.heading)
            chatter = (m['tv_rate_v_c'] / scales.accel_v
                       + m['tv_rate_omega_c'] / scales.accel_omega)
            assert terms[i, :3].tolist() == [float(fail), error, chatter]


def test_the_fast_search_finds_the_thorough_searchs_cost_within_the_noise():
    """On a small problem: fewer evaluations, the validation J within its noise (2 se)."""
    config = load_config(None, {'scenario.dt': 0.01})
    small = dict(budget=150, runs=100, validation_runs=100, progress=False, jobs=1,
                 duration=1.0, laws=['kanayama'], seed=2)
    fast = tune(config, search='fast', **small).summary()
    thorough = tune(config, search='thorough', **small).summary()
    f, t = fast['laws']['kanayama'], thorough['laws']['kanayama']
    assert f['search'] == 'fast' and t['search'] == 'thorough'
    assert f['evaluations'] < t['evaluations'] <= 150
    assert f['training_after']['cost'] <= f['training_before']['cost']
    se = max(fast['validation_after']['cost_se'], thorough['validation_after']['cost_se'])
    assert 0.0 < se < math.inf
    # not worse than the thorough search's beyond the validation's noise
    assert fast['validation_cost_after'] - thorough['validation_cost_after'] <= 2.0 * se
    assert fast['validation_cost_after'] < fast['validation_cost_before']
