"""``fsmc calibrate`` against ``fsmc bringup --plant-only``: the refusals, Ctrl-C, a whole run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip('rclpy')

from fsmc_ros.cli import main  # noqa: E402

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]
REAL_BASE = str(ROOT / 'config' / 'real_base.yaml')
# Fast DDS takes domains up to 232: the shared plant's, the creeping one's, the whole run's
PLANT_DOMAIN = 230
MOVING_DOMAIN = 231
RUN_DOMAIN = 232
# a base the config does not know: a skid steer's turn rate and centre of rotation, seen by
# a true-pose odometry (a localisation), which the calibration is told
UNKNOWN_BASE = ('-p', 'base.omega_gain:=0.7', '-p', 'base.icr_offset:=0.1')
TRUTH = ('-p', 'base.odometry:=truth')


def _env(domain: int) -> dict[str, str]:
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env['PYTHONPATH'] = str(ROOT) + os.pathsep + env.get('PYTHONPATH', '')
    return env


class Plant:
    """``fsmc bringup --plant-only`` in its own process, on its own domain."""

    def __init__(self, tmp: Path, domain: int, *params: str, config: str = REAL_BASE) -> None:
        self.log = tmp / f'plant_{domain}.log'
        with open(self.log, 'wb') as out:
            self.proc = subprocess.Popen(
                [sys.executable, '-m', 'fsmc_ros.cli', 'bringup', '--plant-only', '--config',
                 config, *params], env=_env(domain), stdout=out, stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL)
        deadline = time.monotonic() + 90.0
        while 'Ctrl-C stops it' not in self.log.read_text(errors='replace'):
            assert self.proc.poll() is None, self.log.read_text(errors='replace')
            assert time.monotonic() < deadline, 'the plant never started'
            time.sleep(0.2)

    def stop(self) -> None:
        """Stop it as a user does (Ctrl-C); it stops its node."""
        self.proc.send_signal(signal.SIGINT)
        try:
            assert self.proc.wait(timeout=30) == 0, self.log.read_text(errors='replace')
        finally:
            if self.proc.poll() is None:
                self.proc.kill()


@pytest.fixture(scope='module')
def plant(tmp_path_factory: pytest.TempPathFactory):
    """The shipped base, simulated alone in realtime, as a robot's driver."""
    p = Plant(tmp_path_factory.mktemp('plant'), PLANT_DOMAIN)
    yield p
    p.stop()


def _calibrate(domain: int, *args: str, timeout: float = 120.0,
               stdin: int | None = subprocess.DEVNULL) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'fsmc_ros.cli', 'calibrate', *args],
                          env=_env(domain), capture_output=True, text=True, timeout=timeout,
                          stdin=stdin)


def _one_error_line(err: str) -> str:
    # (after a prompt the line starts behind it: a terminal echoes the answer's newline)
    lines = [ln[ln.index('fsmc: error:'):] for ln in err.splitlines() if 'fsmc: error:' in ln]
    assert len(lines) == 1 and 'Traceback' not in err, err
    return lines[0]


def test_refuses_limits_above_the_config(tmp_path: Path,
                                         capsys: pytest.CaptureFixture) -> None:
    """--v-max, --omega-max above the config's limits: one line, exit 2, nothing written."""
    out = tmp_path / 'cal'
    for args, text in ((['--v-max', '0.6'], "--v-max 0.6 m/s is above the config's limit 0.5"),
                       (['--omega-max', '2'], '--omega-max 2 rad/s is above'),
                       (['--radius', '0'], '--radius = 0: expected a positive number'),
                       (['--remap', '/scan:=/x'], 'expected /odom:=TOPIC')):
        capsys.readouterr()
        assert main(['calibrate', '--out', str(out), '--yes', *args]) == 2
        assert text in _one_error_line(capsys.readouterr().err)
    assert not out.exists()


def test_refuses_without_odometry(plant: Plant, tmp_path: Path,
                                  monkeypatch: pytest.MonkeyPatch,
                                  capsys: pytest.CaptureFixture) -> None:
    """Nothing publishes the odometry topic: refused after the wait, one line, exit 2."""
    monkeypatch.setenv('ROS_DOMAIN_ID', str(PLANT_DOMAIN))   # it publishes /odom only
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    out = tmp_path / 'cal'
    assert main(['calibrate', '--out', str(out), '--yes', '--remap',
                 '/odom:=/base/odom']) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert 'no odometry on /base/odom within 5 s' in line and not out.exists()


def test_refuses_a_moving_robot(tmp_path: Path) -> None:
    """A base that creeps (a slope, seen by a true-pose odometry) is not at rest: exit 2."""
    p = Plant(tmp_path, MOVING_DOMAIN, *TRUTH, '-p', 'base.v_bias:=0.05')
    try:
        res = _calibrate(MOVING_DOMAIN, '--out', str(tmp_path / 'cal'), '--yes', *TRUTH)
    finally:
        p.stop()
    assert res.returncode == 2, res.stderr
    assert 'the robot is moving (|v| up to 0.05' in _one_error_line(res.stderr)
    assert not (tmp_path / 'cal').exists()


def test_refuses_without_confirmation(plant: Plant, tmp_path: Path) -> None:
    """No --yes: no terminal is a refusal, and so is any answer but y on one; exit 2."""
    res = _calibrate(PLANT_DOMAIN, '--out', str(tmp_path / 'cal'))
    assert res.returncode == 2, res.stderr
    assert 'no confirmation: stdin is not a terminal' in _one_error_line(res.stderr)
    import pty
    primary, secondary = pty.openpty()
    try:
        os.write(primary, b'n\n')
        res = _calibrate(PLANT_DOMAIN, '--out', str(tmp_path / 'cal'), stdin=secondary)
    finally:
        os.close(primary)
        os.close(secondary)
    assert res.returncode == 2, res.stderr
    assert 'Is that area free' in res.stderr
    assert 'not confirmed: the robot did not move' in _one_error_line(res.stderr)
    assert not (tmp_path / 'cal').exists()


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@pytest.mark.parametrize('sig, code, how', [
    (signal.SIGINT, 130, 'interrupted (Ctrl-C)'), (signal.SIGTERM, 143, 'terminated (SIGTERM)')],
    ids=['SIGINT', 'SIGTERM'])
def test_ctrl_c_mid_excitation_stops_the_robot_and_keeps_the_bag(
        plant: Plant, tmp_path: Path, sig: signal.Signals, code: int, how: str) -> None:
    """
    SIGINT or SIGTERM while the base moves: a zero command, the bag finished, exit 128 + n.

    Started as a shell's background job is (SIGINT ignored, which Python then leaves so):
    the robot stops all the same.
    """
    from fsmc_ros.bag import BagReader, read_arrays
    out = tmp_path / 'cal'
    err_file = tmp_path / 'calibrate.err'
    with open(err_file, 'wb') as err:
        proc = subprocess.Popen([sys.executable, '-m', 'fsmc_ros.cli', 'calibrate', '--out',
                                 str(out), '--yes', '--duration', '30'],
                                env=_env(PLANT_DOMAIN), stdout=subprocess.PIPE, stderr=err,
                                stdin=subprocess.DEVNULL, preexec_fn=_ignore_sigint)
    try:
        deadline = time.monotonic() + 60.0
        while 'excitation [' not in err_file.read_text(errors='replace'):
            assert proc.poll() is None, err_file.read_text(errors='replace')
            assert time.monotonic() < deadline, 'the excitation never started'
            time.sleep(0.1)
        time.sleep(4.0)   # mid excitation: the base moves
        proc.send_signal(sig)
        assert proc.wait(timeout=60) == code
    finally:
        if proc.poll() is None:
            proc.kill()
    err = err_file.read_text(errors='replace')
    assert f'fsmc: interrupted: stopped: {how}; zero command sent' in err, err
    assert 'Traceback' not in err
    with BagReader(out / 'excitation') as reader:   # finished: summary, indexes
        assert {'/odom', '/cmd_vel'} <= set(reader.topics)
        data = read_arrays(reader, ['/odom', '/cmd_vel'])
    cmd, odom = data['/cmd_vel'], data['/odom']
    assert max(abs(cmd['v']).max(), abs(cmd['omega']).max()) > 0.05   # it moved
    assert cmd['v'][-1] == 0.0 and cmd['omega'][-1] == 0.0            # then a zero command
    assert abs(odom['v'][-1]) < 0.01 and abs(odom['omega'][-1]) < 0.02  # at rest again
    assert 2.0 < odom['t'][-1] - odom['t'][0] < 20.0
    assert how in (out / 'report.md').read_text()


@pytest.mark.long
def test_calibrates_a_base_the_config_does_not_know(tmp_path: Path) -> None:
    """
    The whole loop on a skid steer the config does not know: identified, tuned, validated.

    The identification finds the plant's turn gain and centre of rotation; the validation
    run's measured steady error agrees with the prediction within 2x, for the tuned gains
    and for the config as given (both measured on the plant).
    """
    p = Plant(tmp_path, RUN_DOMAIN, *UNKNOWN_BASE, *TRUTH)
    out = tmp_path / 'cal'
    try:
        res = _calibrate(RUN_DOMAIN, '--out', str(out), '--yes', '--duration', '20',
                         '--validation-duration', '30', '--budget', '40', '--runs', '20',
                         '--baseline', *TRUTH, timeout=400)
    finally:
        p.stop()
    print(res.stdout)
    assert res.returncode == 0, res.stderr
    for name in ('report.md', 'report.json', 'identified.yaml', 'tuned.yaml',
                 'figures/validation.png', 'excitation/metadata.yaml',
                 'validation/metadata.yaml', 'baseline/metadata.yaml'):
        assert (out / name).exists(), name
    report = json.loads((out / 'report.json').read_text())
    ident = report['identification']
    assert ident['base.omega_gain'] == pytest.approx(0.7, abs=0.03)
    assert ident['base.icr_offset'] == pytest.approx(0.1, abs=0.01)
    val, pred = report['validation'], report['prediction']
    tuned = val['tuned']['measured']['steady_position_error']
    shipped = val['baseline']['measured']['steady_position_error']
    assert report['agreement']['within'], report['agreement']
    # the gains written are the ones predicted best on the robot's run (the tune's finalists
    # or the config's own), and on the robot they do better than the config's
    predicted = (pred['after']['steady_position_error'],
                 pred['before']['steady_position_error'])
    choice = report['tune']['choice']
    assert predicted[0] <= predicted[1], (predicted, choice)
    assert 0.5 <= shipped / predicted[1] <= 2.0
    if choice['chosen'] == 'config':
        assert "the config's gains are predicted best" in res.stderr
    else:
        assert tuned < shipped, (tuned, shipped, predicted, choice)
    assert 'steady error measured / predicted' in res.stdout
    # the prediction checked carries the model's own error (here the model is the plant's:
    # at constant commands none), the noise-free one is beside it
    residual = pred['residual']
    assert residual['v']['source'] == 'steady' and residual['v']['rms'] < 1e-3
    assert len(pred['steady_after']) == pred['seeds'] == 5
    lo, hi = pred['spread_after']['steady_position_error']
    assert lo <= pred['after']['steady_position_error'] <= hi
    assert pred['after_noise_free']['steady_position_error'] > 0.0
    text = (out / 'report.md').read_text()
    assert 'predicted, tuned, noise-free' in text and 'predicted + residual, tuned' in text
    assert 'identified_residual:' in (out / 'identified.yaml').read_text()
    from fsmc_ros.core.config import load_config
    load_config(str(out / 'tuned.yaml'))   # a parameters file the nodes and fsmc sim take


def test_the_gains_written_are_the_ones_predicted_best_on_the_validation_run() -> None:
    """
    The choice among the tune's finalists and the config's own gains, offline.

    Every candidate is predicted with the model's own error; the chosen one has the lowest
    steady error, the config is the last candidate, and only finalists near the tune's best
    training cost J are candidates.
    """
    from fsmc_ros.core.config import load_config
    from fsmc_ros.core.excitation import Excitation, open_loop_log
    from fsmc_ros.core.identify import identify
    from fsmc_ros.studies.calibration import choose_gains, NEAR_BEST_SE
    from fsmc_ros.studies.tune import TUNED_GAINS, tune
    config = load_config(REAL_BASE, {'base.omega_gain': 0.7})
    log = open_loop_log(config, Excitation(v_max=0.3, omega_max=0.6, duration=20.0, seed=0))
    identified = identify([log], config, model='first_order')
    result = tune(identified.config, budget=24, runs=8, validation_runs=8, progress=False,
                  duration=10.0, jobs=1)
    finalists = result.laws[result.best].finalists
    assert finalists[0]['gains'] == result.laws[result.best].gains   # the tune's best first
    assert [f['cost'] for f in finalists] == sorted(f['cost'] for f in finalists)
    choice = choose_gains(identified.config, result, 8.0, identified, max_finalists=3)
    names = [c['name'] for c in choice['candidates']]
    assert names[0] == 'tuned' and names[-1] == 'config' and len(names) <= 4
    best = finalists[0]
    for c in choice['candidates'][:-1]:
        assert c['training_cost'] <= best['cost'] + NEAR_BEST_SE * best['cost_se'] + 1e-12
    own = choice['candidates'][-1]
    assert own['gains'] == {n: getattr(config.kinematic, n)
                            for n in TUNED_GAINS[config.kinematic.law]}
    steady = [c['prediction']['metrics']['steady_position_error']
              for c in choice['candidates']]
    assert steady[choice['chosen']] == min(steady)
    chosen = choice['candidates'][choice['chosen']]
    assert choice['config'] is chosen['config']
    assert all(getattr(choice['config'].kinematic, n) == g for n, g in chosen['gains'].items())
    assert choice['config'].base == identified.config.base   # the identified base, kept
    # the candidates' runs, spread over processes, are the runs of one process
    from fsmc_ros.studies.calibration import predict_residual
    alone = predict_residual(chosen['config'], 8.0, identified)
    assert alone['steady'] == chosen['prediction']['steady']
    assert alone['metrics'] == chosen['prediction']['metrics']


# The paper's robot on MuJoCo on wheel velocity servos behind base limits its motors can
# follow (test_identify_structures.PAPER_ON_SERVOS, doc/physics.md)
PAPER_ON_SERVOS = ('-p', 'plant.actuation:=velocity', '-p', 'physics.servo_kp:=2',
                   '-p', 'physics.servo_kv:=0.2', '-p', 'physics.servo_torque_max:=0.5',
                   '-p', 'scenario.dt:=0.02', '-p', 'base.v_max:=0.4',
                   '-p', 'base.omega_max:=0.4', '-p', 'base.accel_v_max:=2.0',
                   '-p', 'base.accel_omega_max:=0.5')


@pytest.mark.long
@pytest.mark.parametrize('robot, params', [('mujoco_skid_steer.yaml', ()),
                                           ('mujoco_paper_robot.yaml', PAPER_ON_SERVOS)],
                         ids=['skid_steer', 'paper_robot'])
def test_calibrates_each_mujoco_robot(tmp_path: Path, robot: str, params: tuple) -> None:
    """
    The whole loop on each physics robot: DIR written, the gains better, the prediction held.

    The gains written do better on the validation run than the config's (both measured on
    the MuJoCo plant), and its steady error is within 2x of the residual-aware prediction.
    """
    config = str(ROOT / 'config' / robot)
    p = Plant(tmp_path, RUN_DOMAIN, *params, config=config)
    out = tmp_path / 'cal'
    try:
        res = _calibrate(RUN_DOMAIN, '--config', config, *params, '--out', str(out), '--yes',
                         '--duration', '30', '--validation-duration', '30', '--budget', '40',
                         '--runs', '20', '--baseline', timeout=900)
    finally:
        p.stop()
    print(res.stdout)
    print(res.stderr[-3000:])
    for name in ('report.md', 'report.json', 'identified.yaml', 'tuned.yaml',
                 'figures/validation.png', 'excitation/metadata.yaml',
                 'validation/metadata.yaml', 'baseline/metadata.yaml'):
        assert (out / name).exists(), name
    report = json.loads((out / 'report.json').read_text())
    val, pred = report['validation'], report['prediction']
    tuned = val['tuned']['measured']['steady_position_error']
    shipped = val['baseline']['measured']['steady_position_error']
    print(f'{robot}: config {shipped * 1e3:.2f} mm, calibrated {tuned * 1e3:.2f} mm '
          f"({report['tune']['choice']['chosen']}), predicted "
          f"{pred['after']['steady_position_error'] * 1e3:.2f} mm, ratio "
          f"{report['agreement']['ratio']:.3g}")
    assert res.returncode == 0, res.stderr[-2000:]
    assert report['agreement']['within'], report['agreement']
    assert tuned < shipped, (tuned, shipped, report['tune']['choice'])
