"""The ``fsmc`` command: output, JSON keys, and one-line errors with exit code 2."""

import json
import subprocess
import sys

import pytest

from fsmc_ros.cli import main

REQUIRED_KEYS = {'convergence_time_before_s', 'convergence_time_after_s', 'mean_abs_xe',
                 'mean_abs_ye', 'mean_abs_theta_e', 'rms_position_error', 'max_abs_tau'}


def test_sim_json_keys_and_values(capsys):
    assert main(['sim', '--reference', 'consistent', '--duration', '3', '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert REQUIRED_KEYS <= set(out)
    assert out['trajectory'] == 'circle' and out['reference'] == 'consistent'
    assert out['convergence_time_before_s'] < 3.0


def test_sim_table_names_the_metrics(capsys):
    assert main(['sim', '--trajectory', 'line', '--duration', '1', '--dt', '0.01']) == 0
    out = capsys.readouterr().out
    assert 'mean_abs_xe' in out and 'line (consistent reference)' in out


@pytest.mark.parametrize('argv,message', [
    (['sim', '--trajectory', 'spiral'], "invalid choice: 'spiral'"),
    (['sim', '--dt', '-1'], 'scenario.dt = -1.0'),
    (['sim', '--duration', 'abc'], "invalid float value: 'abc'"),
    (['sim', '--config', '/nonexistent.yaml'], 'config file not found'),
    (['bench', '--only', 'nothing'], "unknown benchmark 'nothing'"),
    (['frobnicate'], 'invalid choice'),
    ([], 'required'),
])
def test_bad_input_is_one_line_and_exit_2(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and err.startswith('fsmc: error: ') and message in err


def test_bad_yaml_files(tmp_path, capsys):
    cases = {'malformed.yaml': 'kinematic: {k: [', 'unknown.yaml': 'kinematic: {zz: 1}\n',
             'range.yaml': 'dynamic: {mu_v: 0}\n', 'type.yaml': 'scenario: {dt: fast}\n'}
    for name, text in cases.items():
        (tmp_path / name).write_text(text)
        assert main(['sim', '--config', str(tmp_path / name)]) == 2, name
        err = capsys.readouterr().err
        assert err.count('\n') == 1 and name in err


def test_table1_prints_both_tables(capsys):
    assert main(['table1', '--dt', '0.002']) == 0
    out = capsys.readouterr().out
    assert 'Table 1 of the paper' in out
    assert 'Reproduced, paper reference' in out and 'Reproduced, consistent reference' in out
    assert '0.1216' in out and 'Definitions:' in out


def test_bench_fuzzy_ratio(capsys):
    assert main(['bench', '--only', 'fuzzy', '--json']) == 0
    out = json.loads(capsys.readouterr().out)
    assert out['fuzzy_speedup_vs_skfuzzy'] > 1.0


def test_the_sim_and_study_ratios_divide_by_one_floor_measurement():
    # bench_kernel_sim and bench_study both take libm_floor_s(): with no parameter there is
    # one cache entry, so one measurement a process (an argument made a second entry)
    import inspect
    from fsmc_ros.bench import kernel
    assert not inspect.signature(kernel.libm_floor_s).parameters
    kernel.libm_floor_s.cache_clear()
    first = kernel.libm_floor_s()
    assert kernel.libm_floor_s() == first > 0.0
    assert kernel.libm_floor_s.cache_info().misses == 1


def test_console_script_no_traceback():
    proc = subprocess.run([sys.executable, '-m', 'fsmc_ros.cli', 'sim', '--trajectory', 'x'],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and 'Traceback' not in proc.stderr


def test_a_bug_prints_its_traceback_and_asks_to_report_it(monkeypatch, capsys):
    from fsmc_ros.commands import sim

    def broken(args):
        raise ZeroDivisionError('a bug, not a user error')

    monkeypatch.setattr(sim, 'cmd_sim', broken)
    assert main(['sim']) == 3
    err = capsys.readouterr().err
    assert 'Traceback (most recent call last)' in err and 'ZeroDivisionError' in err
    assert 'please report it' in err.splitlines()[-1]


def test_a_plain_value_error_is_a_bug_not_a_usage_error(monkeypatch, capsys):
    from fsmc_ros.commands import sim

    def broken(args):
        raise ValueError('internal inconsistency')

    monkeypatch.setattr(sim, 'cmd_sim', broken)
    assert main(['sim']) == 3
    assert 'Traceback' in capsys.readouterr().err
