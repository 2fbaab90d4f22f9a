"""The compiled loop: one source with the interpreted path, single == batch, its caches."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fsmc_ros.core.batch import simulate_batch
from fsmc_ros.core.config import load_config
from fsmc_ros.core.params import LAWS
from fsmc_ros.core.simulation import SIGNALS, simulate, simulate_interpreted, TRUTH_SIGNALS

# Short runs with the disturbance moved inside them, so that every branch is exercised.
SHORT = {'scenario.duration': 2.0, 'scenario.dt': 0.001}
WINDOW = {f'disturbance.{ch}.{k}': v for ch in ('dv', 'domega', 'r_v', 'r_omega')
          for k, v in (('start', 0.5), ('end', 1.5))}
VARIANTS = {
    'paper': {},
    'odometry_noise': {'plant.odom_noise_xy': 0.004, 'plant.odom_noise_theta': 0.003,
                       'plant.noise_seed': 7},
    'mismatch': {'plant.mass_scale': 1.4, 'plant.inertia_scale': 0.7, 'plant.substeps': 3},
    'limits': {'limits.v_max': 1.5, 'limits.omega_max': 3.0, 'limits.accel_v_max': 20.0,
               'limits.accel_omega_max': 40.0, 'limits.wheel_speed_max': 80.0,
               'dynamic.tau_max': 2.0},
    'step_and_noise_disturbance': {'disturbance.dv.shape': 'step',
                                   'disturbance.domega.shape': 'noise',
                                   'disturbance.domega.seed': 3,
                                   'disturbance.r_v.shape': 'noise',
                                   'disturbance.r_omega.shape': 'none'},
    'consistent_sine': {'scenario.trajectory': 'sine', 'scenario.reference': 'consistent'},
}


def _config(law, variant, file=None):
    return load_config(file, dict(SHORT, **WINDOW, **VARIANTS[variant],
                                  **{'kinematic.law': law}))


def _assert_identical(a, b, where):
    assert set(a) == set(b), where
    for name in a:
        x, y = np.asarray(a[name]), np.asarray(b[name])
        assert x.shape == y.shape, (where, name)
        # bit for bit: the same float64 values, NaN where NaN (none expected)
        assert np.array_equal(x.view(np.int64), y.view(np.int64)), (where, name)


@pytest.mark.parametrize('variant', list(VARIANTS))
@pytest.mark.parametrize('law', LAWS)
def test_compiled_loop_equals_the_interpreted_source_bit_for_bit(law, variant):
    config = _config(law, variant)
    compiled = simulate(config, engine='compiled')
    assert compiled.engine == 'compiled'
    interpreted = simulate_interpreted(config)
    _assert_identical(compiled.data, interpreted.data, (law, variant))
    # and the run did something: it moved and felt the disturbance window
    assert np.ptp(compiled['x']) > 0.1


@pytest.mark.parametrize('file', ['real_base.yaml', 'large_base.yaml'])
def test_compiled_velocity_base_equals_the_interpreted_source(file):
    config = load_config(file, {'scenario.duration': 3.0, 'kinematic.law': 'coupled',
                                'plant.odom_noise_xy': 0.002, 'plant.noise_seed': 5})
    assert config.plant.model == 'velocity'
    compiled = simulate(config, engine='compiled')
    _assert_identical(compiled.data, simulate_interpreted(config).data, file)
    assert 'x_true' in compiled.data


def test_compiled_offset_ism_with_turn_damping_equals_the_interpreted_source():
    # skid_base.yaml damps the turn (kinematic.ism_turn_damping): the filtered derivative of
    # the measured turn rate is controller state in both loops; the disturbance inside the run
    config = load_config('skid_base.yaml', {'scenario.duration': 4.0,
                                            'disturbance.domega.start': 1.0,
                                            'disturbance.domega.end': 2.0})
    assert config.kinematic.law == 'offset_ism' and config.kinematic.ism_turn_damping > 0.0
    compiled = simulate(config, engine='compiled')
    _assert_identical(compiled.data, simulate_interpreted(config).data, 'skid_base')
    undamped = simulate(config.with_values(kinematic__ism_turn_damping=0.0), engine='compiled')
    assert not np.array_equal(compiled['omega_c'], undamped['omega_c'])


# What may differ between the runs of one batch (the rest is shared).
PER_RUN = ('paper', 'odometry_noise', 'step_and_noise_disturbance')


def _variant_runs(law, shared=()):
    extra = {k: v for name in shared for k, v in VARIANTS[name].items()}
    runs = [_config(law, v).with_values(**{k.replace('.', '__'): x for k, x in extra.items()})
            for v in PER_RUN]
    runs.append(runs[0].with_values(scenario__initial_error=[-1.0, 2.5, -0.4],
                                    plant__mass_scale=0.6, plant__inertia_scale=1.3))
    return runs


@pytest.mark.parametrize('shared', [(), ('limits',)])
@pytest.mark.parametrize('threads', [1, 2])
@pytest.mark.parametrize('law', LAWS)
def test_batch_runs_equal_single_runs_bit_for_bit(law, threads, shared):
    configs = _variant_runs(law, shared)
    batch = simulate_batch(configs, threads=threads)
    for i, config in enumerate(configs):
        single = simulate(config).data
        _assert_identical(batch.run(i), single, (law, threads, shared, i))


@pytest.mark.parametrize('shared', [(), ('mismatch',)])
@pytest.mark.parametrize('threads', [1, 2])
def test_laws_run_together_equal_each_law_alone_bit_for_bit(threads, shared):
    # The study's kernel (kernel.run_laws: the laws' steps interleaved, the disturbance
    # evaluated once per time for all of them) gives each law the series of its own batch,
    # wheel angles and disturbance values included; 'mismatch' has 3 RK4 sub-steps.
    from fsmc_ros.core import batch
    base, spec = batch.spec_from_configs(_variant_runs('paper', shared))
    inp = batch._inputs(base, spec, None, SIGNALS)
    models = [batch._model(base.with_values(kinematic__law=law)) for law in LAWS]
    run, _ = batch._laws_runner(spec.size, threads, len(LAWS))
    out = np.empty((spec.size, len(LAWS), len(inp.order), inp.n + 1))
    batch._run_laws_block(run, out, inp, models, 0, spec.size,
                          batch._odometry_noise(inp, 0, spec.size))
    for j, law in enumerate(LAWS):
        alone = simulate_batch(base.with_values(kinematic__law=law), spec, threads=1)
        for i in range(spec.size):
            together = {s: out[i, j, c] for c, s in enumerate(inp.order)}
            own = {s: v for s, v in alone.run(i).items() if s != 't'}
            _assert_identical(together, own, (law, threads, shared, i))
    assert np.ptp(out[2, 0, inp.order.index('r_v')]) > 0.0  # the noise window was felt


def test_batch_of_velocity_bases_equals_single_runs():
    base = load_config('real_base.yaml', {'scenario.duration': 2.0})
    configs = [base, base.with_values(base__wheel_time_constant=0.2, base__delay_steps=2,
                                      base__slip_left=0.05),
               base.with_values(base__encoder_ticks_per_rev=256, plant__odom_noise_xy=0.003)]
    batch = simulate_batch(configs, threads=2, record=SIGNALS + TRUTH_SIGNALS)
    for i, config in enumerate(configs):
        _assert_identical(batch.run(i), simulate(config).data, i)
    assert not np.array_equal(batch.run(0)['x'], batch.run(1)['x'])


def test_batch_records_only_the_asked_signals():
    configs = _variant_runs('paper')[:2]
    batch = simulate_batch(configs, record=('x_e', 'tau_r'))
    assert set(batch.data) == {'t', 'x_e', 'tau_r'}
    assert batch.data['x_e'].shape == (2001, 2)
    _assert_identical({'x_e': batch.data['x_e'][:, 1]},
                      {'x_e': simulate(configs[1])['x_e']}, 'record')


def _run(code, env):
    full = dict(os.environ, FSMC_INSTALL_CACHE='', **env)  # the user cache alone
    return subprocess.run([sys.executable, '-c', code], env=full, capture_output=True,
                          text=True, timeout=600)


# A run (it builds the fuzzy surface) and the smallest kernel: every kernel is made by one
# decorator (``kernel._jit``: ``cache=CACHE_ENABLED``), so it shows where all of them cache;
# the whole kernels' cold compile into a user cache is test_first_run.py's.
CACHE_PROBE = (
    'from fsmc_ros.core import kernel\n'
    'from fsmc_ros.core.config import load_config\n'
    'from fsmc_ros.core.simulation import simulate\n'
    'import numpy as np\n'
    "r = simulate(load_config(None, {'scenario.duration': 0.2}), engine='interpreted')\n"
    'out = np.zeros(2)\n'
    'kernel.series_pass(np.array([1.0, -3.0, 2.0]), out)\n'
    'print(kernel.CACHE_ENABLED, len(r["x"]), *out, kernel.CACHE_DIR)\n')


def test_unwritable_caches_fall_back_to_memory(tmp_path):
    """Neither cache writable: runs and compiled kernels work from memory."""
    blocker = tmp_path / 'a_file'
    blocker.write_text('not a directory')
    # Both cache roots below a regular file: neither can be created.
    out = _run(CACHE_PROBE, {'NUMBA_CACHE_DIR': str(blocker / 'numba'),
                             'XDG_CACHE_HOME': str(blocker / 'cache')})
    assert out.returncode == 0, out.stderr
    assert out.stdout.split()[:4] == ['False', '201', '9.0', '3.0']
    assert blocker.read_text() == 'not a directory'


def test_compile_cache_and_fuzzy_surface_go_to_the_user_cache(tmp_path):
    """NUMBA_CACHE_DIR set: the kernels cache below it, the fuzzy surface in XDG's cache."""
    out = _run(CACHE_PROBE, {'NUMBA_CACHE_DIR': str(tmp_path / 'nb'),
                             'XDG_CACHE_HOME': str(tmp_path / 'xdg')})
    assert out.returncode == 0, out.stderr
    enabled, *_, cache_dir = out.stdout.split()
    assert enabled == 'True' and Path(cache_dir).parent == tmp_path / 'nb'
    assert any(p.suffix == '.nbi' for p in Path(cache_dir).rglob('*'))  # numba's index files
    surfaces = list((tmp_path / 'xdg' / 'fsmc_ros' / 'fuzzy').glob('surface-*.npy'))
    assert len(surfaces) == 1


def test_fuzzy_surface_cache_holds_the_surface_and_a_damaged_entry_is_rebuilt(
        tmp_path, monkeypatch):
    from fsmc_ros.core import fuzzy
    from fsmc_ros.core.params import FuzzyParams
    monkeypatch.setenv('XDG_CACHE_HOME', str(tmp_path))
    params = FuzzyParams(surface_points=41, universe_points=41)
    fuzzy._surface.cache_clear()
    table = fuzzy._surface(params)
    (entry,) = (tmp_path / 'fsmc_ros' / 'fuzzy').glob('surface-*.npy')
    assert np.array_equal(np.load(entry), fuzzy.compute_surface(params))
    entry.write_bytes(b'garbage')
    fuzzy._surface.cache_clear()
    assert np.array_equal(fuzzy._surface(params), table)
    assert np.array_equal(np.load(entry), table)  # rewritten
    fuzzy._surface.cache_clear()


def test_batch_metrics_equal_the_single_runs_metrics_exactly():
    configs = _variant_runs('smc_sign')
    batch = simulate_batch(configs).metrics()
    for i, config in enumerate(configs):
        single = simulate(config).metrics()
        assert batch[i] == single, i
    assert batch[0]['hf_share_tau'] > 0.0 and batch[0]['tv_rate_v_c'] > 0.0
