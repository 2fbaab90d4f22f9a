"""
A study, a tuning and an analysis on a real Dask cluster equal the in-process results.

The fixture starts ``dask scheduler`` and two ``dask worker`` processes (no nanny, one
thread each) on 127.0.0.1 with no dashboard, and stops exactly those processes by pid.
"""

import json
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from fsmc_ros.cli import main
from fsmc_ros.core.config import load_config
from fsmc_ros.studies.cluster import chunks
from fsmc_ros.studies.study import run_study
from fsmc_ros.studies.tune import tune

distributed = pytest.importorskip('distributed')

# 520 runs: a chunk of 500 and one of 20 (cluster.CHUNK_RUNS), so two tasks per law.
STUDY = dict(runs=520, seed=7, duration=0.4, dt=0.002, laws=('coupled', 'kanayama'),
             progress=False)
TUNE = dict(laws=['paper'], budget=10, seed=3, runs=6, validation_runs=6, progress=False,
            duration=0.6)


def _stop(procs):
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


@pytest.fixture(scope='module')
def cluster(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('dask')
    info = tmp / 'scheduler.json'
    dask = [sys.executable, '-m', 'dask']
    procs = [subprocess.Popen(dask + ['scheduler', '--host', '127.0.0.1', '--port', '0',
                                      '--no-dashboard', '--scheduler-file', str(info)],
                              cwd=tmp, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 30.0
        while not info.exists() or not info.read_text():
            assert procs[0].poll() is None, 'dask scheduler exited'
            assert time.monotonic() < deadline, 'dask scheduler did not start'
            time.sleep(0.1)
        time.sleep(0.2)  # the file is written at once; read it whole
        address = json.loads(info.read_text())['address']
        for i in range(2):
            procs.append(subprocess.Popen(
                dask + ['worker', address, '--host', '127.0.0.1', '--no-dashboard',
                        '--no-nanny', '--nthreads', '1', '--name', f'w{i}'],
                cwd=tmp, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with distributed.Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=30)
            assert len(client.scheduler_info()['workers']) == 2
        yield address
    finally:
        _stop(procs[::-1])


def test_study_on_the_cluster_equals_in_process(cluster):
    assert len(chunks(STUDY['runs'])) == 2
    here = run_study(jobs=1, **STUDY)
    there = run_study(scheduler=cluster, **STUDY)
    assert len(there.metrics['coupled']) == 520
    assert there.metrics == here.metrics
    for law in here.success:
        assert np.array_equal(there.success[law], here.success[law])
    # and two local processes give the same again
    assert run_study(jobs=2, **STUDY).metrics == here.metrics


def test_tuning_on_the_cluster_equals_in_process(cluster):
    config = load_config(None, {'scenario.dt': 0.005})
    here = tune(config, jobs=1, **TUNE).summary()
    there = tune(config, scheduler=cluster, **TUNE).summary()
    for key in ('gains', 'validation_cost_before', 'validation_cost_after',
                'success_rate_before', 'success_rate_after'):
        assert there[key] == here[key], key
    assert there['laws']['paper']['evaluations'] == 10
    # the search moved the gains: the comparison is not of two untouched configs
    assert here['gains'] != here['gains_before']


def test_analyze_on_the_cluster_equals_in_process(cluster, tmp_path, capsys):
    bags = []
    for i, law in enumerate(('paper', 'kanayama')):
        out = tmp_path / f'run{i}'
        assert main(['sim', '--duration', '1', '--dt', '0.005', '--controller', law,
                     '--json', '--out', str(out)]) == 0
        bags.append(str(out))
    capsys.readouterr()
    assert main(['analyze', '--json', *bags]) == 0
    here = json.loads(capsys.readouterr().out)
    assert main(['analyze', '--json', '--scheduler', cluster, *bags]) == 0
    there = json.loads(capsys.readouterr().out)
    assert set(there) == set(bags)
    assert there == here


def test_bad_scheduler_is_one_line(capsys):
    assert main(['study', '--runs', '2', '--scheduler', 'localhost:8786']) == 2
    err = capsys.readouterr().err
    assert err.startswith('fsmc: error: --scheduler') and err.count('\n') == 1


def test_path_study_on_the_cluster_equals_in_process(cluster):
    from fsmc_ros.core.config import find_config
    from fsmc_ros.studies.path_study import run_path_study
    route = str(find_config('paper.yaml').parent / 'routes' / 's_turns.csv')
    config = load_config(None, {'scenario.dt': 0.005})
    kw = dict(runs=2, seed=1, laws=('paper', 'kanayama'), config=config)
    here = run_path_study(route, jobs=1, **kw).summary()
    there = run_path_study(route, scheduler=cluster, **kw).summary()
    assert there['laws'] == here['laws']
    assert here['laws']['paper']['runs'] == 2
