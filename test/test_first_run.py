"""The first run on a cold compile cache: which loop runs, what it says, what compiles where."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fsmc_ros.core import compiled
from fsmc_ros.core.config import load_config
from fsmc_ros.core.metrics import compute_metrics
from fsmc_ros.core.simulation import metric_series, simulate, simulate_interpreted

INTERPRETED_LINE = 'this run is interpreted'


def _env(tmp_path, **extra):
    """
    The environment of a fresh install: every cache below ``tmp_path``, no overrides.

    No install cache (the kernels not compiled at install) unless ``extra`` names one.
    """
    env = {k: v for k, v in os.environ.items()
           if k not in ('NUMBA_CACHE_DIR', 'FSMC_ENGINE', 'FSMC_BACKGROUND_COMPILE')}
    env['XDG_CACHE_HOME'] = str(tmp_path / 'xdg')
    env['FSMC_INSTALL_CACHE'] = ''
    env.update(extra)
    return env


def _fsmc(args, env, timeout=600):
    return subprocess.run([sys.executable, '-m', 'fsmc_ros.cli', *args], env=env,
                          capture_output=True, text=True, timeout=timeout)


def _wait_gone(pid, timeout):
    """Wait until process ``pid`` (not our child) is gone; stop it and fail after timeout."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.2)
    os.kill(pid, signal.SIGTERM)
    pytest.fail(f'the background compile {pid} still ran after {timeout} s')


def test_cold_sim_without_background_compile_says_so(tmp_path):
    out = _fsmc(['sim', '--json', '--duration', '0.5'],
                _env(tmp_path, FSMC_BACKGROUND_COMPILE='0'))
    assert out.returncode == 0, out.stderr
    assert INTERPRETED_LINE in out.stderr and 'no background compile' in out.stderr
    assert not list((tmp_path / 'xdg').rglob(compiled.LOCK))
    assert 'mean_abs_xe' in out.stdout


@pytest.fixture
def cold(tmp_path, monkeypatch):
    """A cold cache for this process: no stamps, nothing compiled here, no background."""
    from fsmc_ros.core import kernel  # noqa: F401  (imported on the real cache directory)
    monkeypatch.setattr(compiled, 'CACHE_DIR', tmp_path / 'kernel')
    monkeypatch.setattr(compiled, 'loaded', lambda name: False)
    monkeypatch.setattr(compiled, '_NOTED', set())
    monkeypatch.delenv('FSMC_ENGINE', raising=False)
    monkeypatch.setenv('FSMC_BACKGROUND_COMPILE', '0')
    return tmp_path / 'kernel'


def test_single_run_follows_the_stamp_and_the_loops_agree_bit_for_bit(cold, capsys):
    config = load_config(None, {'scenario.duration': 1.0, 'kinematic.law': 'coupled',
                                'plant.odom_noise_xy': 0.003, 'plant.noise_seed': 4})
    cold_run = simulate(config)
    assert cold_run.engine == 'interpreted'
    assert INTERPRETED_LINE in capsys.readouterr().err
    simulate(config)
    assert capsys.readouterr().err == ''  # said once per process
    compiled._record('run_serial', None)
    assert compiled.is_ready('run_serial')
    warm_run = simulate(config)
    assert warm_run.engine == 'compiled'
    for name, series in cold_run.data.items():
        assert np.array_equal(series.view(np.int64), warm_run[name].view(np.int64)), name


def test_a_stamp_of_another_numba_install_is_not_ready(cold):
    cold.mkdir()
    (cold / 'ready-run_serial').write_text('/elsewhere/numba/__init__.py 1 3.11')
    assert not compiled.is_ready('run_serial')
    assert compiled.single_run_engine(1000) == 'interpreted'


def test_a_long_cold_run_compiles_rather_than_run_interpreted(cold, monkeypatch):
    monkeypatch.setattr(compiled, 'INTERPRETED_STEPS_MAX', 100)
    assert compiled.single_run_engine(100) == 'interpreted'
    assert compiled.single_run_engine(101) == 'compiled'


def test_the_engine_setting_forces_a_loop(cold, monkeypatch):
    monkeypatch.setenv('FSMC_ENGINE', 'compiled')
    assert compiled.single_run_engine(10) == 'compiled'
    assert compiled.metric_passes_engine(1) == 'compiled'
    monkeypatch.setenv('FSMC_ENGINE', 'interpreted')
    assert compiled.single_run_engine(10 ** 9) == 'interpreted'
    monkeypatch.setenv('FSMC_ENGINE', 'fast')
    with pytest.raises(ValueError, match='FSMC_ENGINE'):
        compiled.single_run_engine(10)


def test_a_running_background_compile_is_not_started_twice(cold, monkeypatch):
    monkeypatch.setenv('FSMC_BACKGROUND_COMPILE', '1')
    cold.mkdir()
    (cold / compiled.LOCK).write_text(f'{os.getpid()}\n')  # a live process holds it
    assert compiled.start_background_compile(['run_serial']) == os.getpid()
    assert (cold / compiled.LOCK).read_text() == f'{os.getpid()}\n'


def test_the_metric_passes_as_written_equal_the_compiled_ones(cold, monkeypatch):
    config = load_config(None, {'scenario.reference': 'consistent'})  # 10 s, converges
    result = simulate_interpreted(config)
    series = metric_series(result.data, config)
    assert compiled.metric_passes_engine(1) == 'interpreted'
    as_written = compute_metrics(series, result.disturbance_window)
    monkeypatch.setenv('FSMC_ENGINE', 'compiled')
    assert compute_metrics(series, result.disturbance_window) == as_written
    assert as_written['convergence_time_before_s'] is not None
    # more runs than INTERPRETED_ROWS_MAX compile them even on a cold cache
    monkeypatch.delenv('FSMC_ENGINE')
    assert compiled.metric_passes_engine(compiled.INTERPRETED_ROWS_MAX + 1) == 'compiled'


def test_the_memberships_equal_scikit_fuzzy_bit_for_bit():
    import skfuzzy
    from fsmc_ros.core import fuzzy
    u = np.linspace(-2.0, 2.0, 401)
    for abc in fuzzy._UNIT_SETS:
        abc = tuple(1.5 * v for v in abc)
        assert np.array_equal(fuzzy._trimf(u, abc), skfuzzy.trimf(u, list(abc)))


def test_the_cache_is_named_by_every_source_compiled_in():
    from fsmc_ros.core import kernel
    names = {Path(m.__file__).name for m in kernel._SOURCES} | {'kernel.py'}
    assert names == set(compiled.SOURCE_FILES)
    assert kernel.CACHE_DIR == compiled.CACHE_DIR


def _install_cache_of_this_session(tmp_path, stamp=None):
    """An install cache holding this session's compiled single-run kernel and passes."""
    from fsmc_ros.core import metrics
    simulate(load_config(None, {'scenario.duration': 0.01}), engine='compiled')
    metrics.compiled_passes()
    assert compiled.is_ready('run_serial') and compiled.is_ready('passes')
    target = tmp_path / 'inst' / 'fsmc_ros' / 'numba' / compiled.CACHE_DIR.name
    for path in compiled.CACHE_DIR.rglob('*'):
        if path.is_file() and path.name not in (compiled.LOCK, compiled.LOG):
            dest = target / path.relative_to(compiled.CACHE_DIR)
            dest.parent.mkdir(parents=True, exist_ok=True)
            dest.write_bytes(path.read_bytes())
            if stamp is not None and path.name.startswith('ready-'):
                dest.write_text(stamp)
    return tmp_path / 'inst'


def test_an_install_cache_seeds_an_empty_user_cache_and_nothing_compiles(tmp_path):
    install = _install_cache_of_this_session(tmp_path)
    sim = ['sim', '--json', '--duration', '1.0']
    seeded = _fsmc(sim, _env(tmp_path, FSMC_INSTALL_CACHE=str(install)))
    assert seeded.returncode == 0, seeded.stderr
    assert seeded.stderr == ''  # compiled from the first run: no interpreted run, no compile
    (kernel_dir,) = (tmp_path / 'xdg' / 'fsmc_ros' / 'numba').glob('kernel-*')
    assert kernel_dir.name == compiled.CACHE_DIR.name
    assert (kernel_dir / 'ready-run_serial').is_file() and (kernel_dir / 'ready-passes').is_file()
    assert any(p.suffix == '.nbc' for p in kernel_dir.rglob('*'))  # numba's code, copied
    # the same figures as the interpreted run of a package installed without the cache
    interpreted = _fsmc(sim, _env(tmp_path / 'bare', FSMC_BACKGROUND_COMPILE='0'))
    assert INTERPRETED_LINE in interpreted.stderr
    assert json.loads(seeded.stdout) == json.loads(interpreted.stdout)


def test_stamps_of_another_install_on_the_user_cache_are_replaced_by_the_installs(tmp_path):
    # another venv (another numba install) used this user cache first: its stamps do not
    # hold for this one, and must not keep the install's kernels out
    install = _install_cache_of_this_session(tmp_path)
    kernel_dir = tmp_path / 'xdg' / 'fsmc_ros' / 'numba' / compiled.CACHE_DIR.name
    kernel_dir.mkdir(parents=True)
    for name in compiled.KERNELS:
        (kernel_dir / f'ready-{name}').write_text('/other/venv/numba/__init__.py 1 3.11')
    out = _fsmc(['sim', '--json', '--duration', '0.5'],
                _env(tmp_path, FSMC_INSTALL_CACHE=str(install), FSMC_BACKGROUND_COMPILE='0'))
    assert out.returncode == 0, out.stderr
    assert out.stderr == ''   # compiled, nothing compiled
    assert (kernel_dir / 'ready-run_serial').read_text() == \
        (install / 'fsmc_ros' / 'numba' / compiled.CACHE_DIR.name / 'ready-run_serial').read_text()


ONE_RUN = '''
import sys
from fsmc_ros.cli import main
code = main(['sim', '--json'] + sys.argv[1:])
print('numba' in sys.modules, file=sys.stderr)
sys.exit(code)
'''


def test_one_short_sim_runs_interpreted_where_loading_numba_would_take_longer(tmp_path):
    install = _install_cache_of_this_session(tmp_path)
    env = _env(tmp_path, FSMC_INSTALL_CACHE=str(install), FSMC_BACKGROUND_COMPILE='0')

    def sim(*args, **extra):
        out = subprocess.run([sys.executable, '-c', ONE_RUN, *args], capture_output=True,
                             text=True, timeout=600, env=dict(env, **extra))
        assert out.returncode == 0, out.stderr
        return json.loads(out.stdout), out.stderr.split()
    # the paper's 10 s at 1 ms (10 001 steps) on a warm cache: interpreted, silently
    short, err = sim('--duration', '10')
    assert err == ['False']   # numba never imported: neither the loop nor the passes
    assert short == sim('--duration', '10', FSMC_ENGINE='compiled')[0]   # the same figures
    # past ONE_RUN_STEPS_MAX steps the compiled loop is sooner
    assert 20_000 > compiled.ONE_RUN_STEPS_MAX
    assert sim('--duration', '20')[1] == ['True']


ONE_ANALYZE = '''
import sys
from fsmc_ros.cli import main
code = main(['analyze', '--json'] + sys.argv[1:])
print('numba' in sys.modules, file=sys.stderr)
sys.exit(code)
'''


def test_the_metrics_of_one_short_bag_are_computed_without_loading_numba(tmp_path):
    """
    fsmc analyze of a 10 s bag (10 001 samples) on a warm cache: the passes as written.

    Importing numba and loading the compiled passes would take longer than the passes
    (compiled.PASSES_SAMPLES_MAX); the figures are the compiled passes' own. Past that many
    samples, or with numba imported, the compiled passes are loaded.
    """
    install = _install_cache_of_this_session(tmp_path)
    env = _env(tmp_path, FSMC_INSTALL_CACHE=str(install), FSMC_BACKGROUND_COMPILE='0')
    bag = tmp_path / 'run'
    sim = _fsmc(['sim', '--duration', '10', '--out', str(bag)], env)
    assert sim.returncode == 0, sim.stderr

    def analyze(**extra):
        out = subprocess.run([sys.executable, '-c', ONE_ANALYZE, str(bag)], capture_output=True,
                             text=True, timeout=600, env=dict(env, **extra))
        assert out.returncode == 0, out.stderr
        return json.loads(out.stdout), out.stderr.split()[-1]
    short, numba_loaded = analyze()
    assert numba_loaded == 'False'
    assert short == analyze(FSMC_ENGINE='compiled')[0]   # the same figures
    engines = subprocess.run([sys.executable, '-c', ENGINES], capture_output=True, text=True,
                             timeout=600, env=env)
    assert engines.returncode == 0, engines.stderr
    assert engines.stdout.split() == ['interpreted', 'interpreted', 'compiled', 'compiled']


ENGINES = '''
from fsmc_ros.core import compiled
n = compiled.PASSES_SAMPLES_MAX
print(compiled.metric_passes_engine(1, 10_001), compiled.metric_passes_engine(2, n),
      compiled.metric_passes_engine(1, n + 1))
import numba  # noqa: F401
print(compiled.metric_passes_engine(1, 10_001))
'''


def test_an_install_cache_of_another_numba_is_not_taken(tmp_path):
    install = _install_cache_of_this_session(tmp_path, stamp='/elsewhere/numba 1 3.11')
    out = _fsmc(['sim', '--json', '--duration', '0.5'],
                _env(tmp_path, FSMC_INSTALL_CACHE=str(install), FSMC_BACKGROUND_COMPILE='0'))
    assert out.returncode == 0, out.stderr
    assert INTERPRETED_LINE in out.stderr
    assert not list((tmp_path / 'xdg').rglob('ready-*'))


def test_precompile_install_compiles_the_kernels_into_the_install_cache(tmp_path, monkeypatch,
                                                                        capsys):
    from fsmc_ros.core import precompile
    monkeypatch.setenv('FSMC_INSTALL_CACHE', str(tmp_path / 'inst'))
    # two of the kernels, one process each (the whole set takes ~20 s on two cores)
    monkeypatch.setattr(precompile, 'INSTALL_GROUPS', (('passes',), ('replay_base',)))
    stale = tmp_path / 'inst' / 'fsmc_ros' / 'numba' / 'kernel-0123456789abcdef0123'
    stale.mkdir(parents=True)
    (stale / 'ready-run_serial').write_text('an earlier checkout')
    assert precompile.install(jobs=2) == 0
    assert not stale.exists()   # another source's kernels: pruned
    err = capsys.readouterr().err
    assert 'compiling every kernel into the install cache' in err
    kernel_dir = tmp_path / 'inst' / 'fsmc_ros' / 'numba' / compiled.CACHE_DIR.name
    assert {p.name for p in kernel_dir.glob('ready-*')} == {'ready-passes', 'ready-replay_base'}
    assert compiled._install_ready(kernel_dir)
    monkeypatch.setenv('FSMC_INSTALL_CACHE', '')
    assert precompile.install() == 2
    assert 'no install cache' in capsys.readouterr().err


STUDY = '''
import os, sys
from numba.core import event
log = open(sys.argv[1], 'a', buffering=1)


class Compiles(event.Listener):
    def on_start(self, e):
        log.write(f"compile {os.getpid()} {e.data['dispatcher'].py_func.__name__}\\n")

    def on_end(self, e):
        pass


event.register('numba:compile', Compiles())
os.register_at_fork(after_in_child=lambda: log.write(f'fork {os.getpid()}\\n'))
from fsmc_ros.studies.study import run_study
run_study(runs=501, seed=1, duration=0.05, dt=0.001, jobs=2, progress=False)
log.write(f'parent {os.getpid()}\\n')
'''
TUNE = STUDY.split('from fsmc_ros.studies.study')[0] + '''
from fsmc_ros.core.config import load_config
from fsmc_ros.studies.tune import tune
tune(load_config(), budget=5, runs=4, validation_runs=4, jobs=2, progress=False,
     duration=0.05)
log.write(f'parent {os.getpid()}\\n')
'''


def _events(path):
    return [line.split() for line in path.read_text().splitlines()]


def test_a_first_sim_a_study_then_a_tuning_on_one_cold_cache(tmp_path):
    """
    One cold cache, as a new install meets it (each kernel compiled once, in one test).

    A first sim runs interpreted and starts compiling the single-run kernel in the
    background; a study started at once compiles its own kernel in the parent (on the other
    core, beside the background compile), before its first worker is forked. Then the sim
    runs compiled with the same figures, a tuning compiles nothing (the single-run kernel is
    there) in the parent or its workers, and a second study compiles nothing and says
    nothing.
    """
    env = _env(tmp_path)
    sim = ['sim', '--json', '--duration', '1.0']
    first = _fsmc(sim, env)
    assert first.returncode == 0, first.stderr
    assert INTERPRETED_LINE in first.stderr
    assert 'compiling it in the background' in first.stderr
    pid = int(first.stderr.split('(pid ')[1].split(',')[0])
    # the study's kernel is cold: compiled in the parent before its workers fork
    events = tmp_path / 'events.log'
    out = subprocess.run([sys.executable, '-c', STUDY, str(events)], env=env,
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr
    assert 'compiling the study kernel, once per install' in out.stderr
    study = _events(events)
    parent = next(int(w[1]) for w in study if w[0] == 'parent')
    forks = [i for i, w in enumerate(study) if w[0] == 'fork']
    compiles = [i for i, w in enumerate(study) if w[0] == 'compile']
    assert len(forks) == 2   # two chunks, two worker processes
    assert compiles and max(compiles) < min(forks)
    assert {int(study[i][1]) for i in compiles} == {parent}
    assert 'run_laws_serial' in {study[i][2] for i in compiles}   # the workers' kernel
    _wait_gone(pid, 600)
    (kernel_dir,) = (tmp_path / 'xdg' / 'fsmc_ros' / 'numba').glob('kernel-*')
    assert (kernel_dir / 'ready-run_serial').is_file()
    assert (kernel_dir / 'ready-passes').is_file()
    assert not (kernel_dir / compiled.LOCK).exists()
    assert any(p.suffix == '.nbi' for p in kernel_dir.rglob('*'))  # numba's index files
    assert len(list((tmp_path / 'xdg' / 'fsmc_ros' / 'fuzzy').glob('surface-*.npy'))) == 1
    log = (kernel_dir / compiled.LOG).read_text()
    assert 'compiling the single-run kernel, once per install' in log and 'done' in log
    times = json.loads((tmp_path / 'xdg' / 'fsmc_ros' / 'numba' / 'compile-times.json')
                       .read_text())
    assert times['run_serial'] > 0.0
    warm = _fsmc(sim, env)
    assert warm.returncode == 0, warm.stderr
    assert INTERPRETED_LINE not in warm.stderr and 'compiling' not in warm.stderr
    assert json.loads(warm.stdout) == json.loads(first.stdout)
    # the tuning runs the single-run kernel the sim compiled: nothing to compile anywhere
    events.unlink()
    out = subprocess.run([sys.executable, '-c', TUNE, str(events)], env=env,
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr
    assert 'compiling' not in out.stderr
    tuning = _events(events)
    assert [w for w in tuning if w[0] == 'fork'], tuning   # it did fork its workers
    assert not [w for w in tuning if w[0] == 'compile'], tuning
    # the second study on this cache compiles nothing and says nothing of it
    events.unlink()
    again = subprocess.run([sys.executable, '-c', STUDY, str(events)], env=env,
                           capture_output=True, text=True, timeout=900)
    assert again.returncode == 0, again.stderr
    assert 'compiling' not in again.stderr
    assert not [w for w in _events(events) if w[0] == 'compile']
