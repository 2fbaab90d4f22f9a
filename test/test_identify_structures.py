"""``fsmc identify`` chooses the base's structure: second order, breakaway, world drift."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from fsmc_ros import topics as tp
from fsmc_ros.bag import cdr
from fsmc_ros.bag.writer import BagWriter, default_qos
from fsmc_ros.cli import main
from fsmc_ros.core.config import load_config, render_yaml
from fsmc_ros.core.excitation import Excitation, open_loop_log
from fsmc_ros.core.structures import STRUCTURES

# A base of real_base.yaml seen by a localisation (true pose), with gains and biases.
COMMON = {'base.odometry': 'truth', 'base.delay_steps': 1, 'base.v_gain': 0.95,
          'base.omega_gain': 0.7, 'base.v_bias': 0.01, 'base.omega_bias': -0.03}
SECOND = {'base.wheel_time_constant': 0.0, 'base.v_natural_frequency': 12.0,
          'base.v_damping': 0.25, 'base.omega_natural_frequency': 9.0,
          'base.omega_damping': 0.4}
BREAKAWAY = {'base.wheel_time_constant': 0.08, 'base.omega_breakaway': 0.15,
             'base.omega_kinetic': 0.06}
DRIFT = {'base.wheel_time_constant': 0.08, 'base.drift_x': 0.03, 'base.drift_y': -0.02}
# v 1 + 0.6 |omega| times slower (a skid steer's tyres sliding sideways while it turns)
TURN_LAG = {**SECOND, 'base.v_damping': 0.9, 'base.v_lag_per_turn': 0.6}
# and a turn that sticks, then breaks loose gradually (the slip taking hold over 0.15 s)
TURN_LAG_BREAKAWAY = {**TURN_LAG, 'base.omega_breakaway': 0.15, 'base.omega_kinetic': 0.06,
                      'base.omega_slip_time': 0.15}
BASES = {'second_order': SECOND, 'first_order+breakaway': BREAKAWAY,
         'first_order+drift': DRIFT, 'second_order+turn_lag': TURN_LAG,
         'second_order+turn_lag+breakaway': TURN_LAG_BREAKAWAY}
NOISE = (0.003, 0.01)   # odometry velocity noise (std) [m/s, rad/s]


def _excitation_bag(path: Path, values: dict, seed: int = 0) -> tuple[Path, Path]:
    """A 40 s excitation log of the base (velocity noise added) and its config file."""
    config = load_config('real_base.yaml', {**COMMON, **values})
    log = open_loop_log(config, Excitation(v_max=0.4, omega_max=1.2, duration=40.0, seed=1))
    rng = np.random.default_rng(seed)
    log = dataclasses.replace(log, v=log.v + rng.normal(0.0, NOISE[0], len(log.t)),
                              omega=log.omega + rng.normal(0.0, NOISE[1], len(log.t)))
    with BagWriter(path) as bag:
        bag.add_topic(tp.ODOM, tp.TYPES[tp.ODOM], [default_qos()])
        bag.add_topic(tp.CMD_VEL, 'geometry_msgs/msg/Twist', [default_qos()])
        for k in range(len(log.t)):
            ns = int(round(log.t[k] * 1e9))
            msg = cdr.zero_message(tp.TYPES[tp.ODOM])
            msg['header'] = {'stamp': {'sec': ns // 10 ** 9, 'nanosec': ns % 10 ** 9},
                             'frame_id': 'odom'}
            msg['pose']['pose']['position'] = {'x': log.x[k], 'y': log.y[k], 'z': 0.0}
            msg['pose']['pose']['orientation'] = {'x': 0.0, 'y': 0.0,
                                                  'z': math.sin(0.5 * log.theta[k]),
                                                  'w': math.cos(0.5 * log.theta[k])}
            msg['twist']['twist']['linear']['x'] = log.v[k]
            msg['twist']['twist']['angular']['z'] = log.omega[k]
            bag.write(tp.ODOM, cdr.encode(tp.TYPES[tp.ODOM], msg), ns, ns)
            cmd = {'linear': {'x': log.v_cmd[k], 'y': 0.0, 'z': 0.0},
                   'angular': {'x': 0.0, 'y': 0.0, 'z': log.omega_cmd[k]}}
            bag.write(tp.CMD_VEL, cdr.encode('geometry_msgs/msg/Twist', cmd), ns, ns)
    file = path.parent / f'{path.name}.yaml'
    file.write_text(render_yaml(config), encoding='utf-8')
    return path, file


def _identify(capsys: pytest.CaptureFixture, *args: str) -> tuple[int, dict, str]:
    capsys.readouterr()
    rc = main(['identify', *args, '--json'])
    out, err = capsys.readouterr()
    return rc, (json.loads(out) if rc == 0 else {}), err


@pytest.mark.parametrize('structure', list(BASES))
def test_each_structure_is_chosen_and_recovered(structure: str, tmp_path: Path,
                                                capsys: pytest.CaptureFixture) -> None:
    """Held-out fits >= 90 %, the true structure chosen, the truth within its intervals."""
    values = {**COMMON, **BASES[structure]}
    bag, config = _excitation_bag(tmp_path / 'excite', BASES[structure])
    rc, got, err = _identify(capsys, str(bag), '--config', str(config))
    assert rc == 0, err
    assert got['structure'] == structure, got['comparison']
    assert got['fit_percent_v'] >= 90.0 and got['fit_percent_omega'] >= 90.0, got
    assert abs(got['delay_total_s'] - 0.02) < 1e-9
    chosen = [row for row in got['comparison'] if row['chosen']]
    assert len(chosen) == 1 and chosen[0]['structure'] == structure
    assert len(got['comparison']) == len(STRUCTURES)
    for key, truth in values.items():
        if key in got['intervals'] and key != 'base.delay':
            lo, hi = got['intervals'][key]
            assert lo <= truth <= hi, (key, truth, lo, hi)
    assert set(got['intervals']) >= {k for k in values if k not in (
        'base.odometry', 'base.delay_steps', 'base.wheel_time_constant')} - {
        'base.omega_gain'}, got['intervals']
    assert got['closed_loop'] == ''


def test_a_feature_null_within_a_richer_structure_is_not_chosen(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """
    A second-order base that sticks and slips, without a turn lag: second_order+breakaway.

    second_order+turn_lag+breakaway nests it (at a turn lag of 0) as well as
    second_order+turn_lag: its turn lag is null at 95 % here, so it is not chosen, however
    its held-out fit compares.
    """
    values = {**SECOND, 'base.omega_breakaway': 0.15, 'base.omega_kinetic': 0.06,
              'base.omega_slip_time': 0.1}
    bag, config = _excitation_bag(tmp_path / 'excite', values)
    rc, got, err = _identify(capsys, str(bag), '--config', str(config))
    assert rc == 0, err
    assert got['structure'] == 'second_order+breakaway', got['comparison']
    rows = {row['structure']: row for row in got['comparison']}
    assert not rows['second_order+turn_lag+breakaway']['significant'], rows
    for key in ('base.omega_kinetic', 'base.omega_slip_time'):
        lo, hi = got['intervals'][key]
        assert lo <= values[key] <= hi, (key, lo, hi)


@pytest.mark.parametrize('structure', ['first_order+turn_lag',
                                       'second_order+turn_lag+breakaway'])
def test_a_turn_lag_on_its_bound_of_0_or_holding_0_is_null(structure: str) -> None:
    """The nesting rule on a fit: a turn lag at its bound 0, or whose interval holds 0."""
    from fsmc_ros.core.identify import _Fit, _significant

    def fit(value: float, interval: list | None, at_bound: list) -> _Fit:
        intervals = {} if interval is None else {'base.v_lag_per_turn': interval}
        return _Fit(structure, 1, {'v_lag_per_turn': value, 'omega_breakaway': 0.1},
                    intervals, [], [], at_bound, 5, inflation=2.0)

    assert not _significant(fit(0.0, None, ['v_lag_per_turn']))   # fixed on its bound 0
    assert _significant(fit(2.0, None, ['v_lag_per_turn']))       # on its upper bound
    assert not _significant(fit(0.1, [0.04, 0.16], []))   # widened x2: [-0.02, 0.22]
    assert _significant(fit(0.1, [0.07, 0.13], []))       # widened: [0.04, 0.16]


def test_the_printed_table_and_a_parameter_at_its_bound(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture) -> None:
    """A lag of 0 forced to first_order sits on its bound: said so, not 'not identifiable'."""
    bag, config = _excitation_bag(tmp_path / 'nolag', {'base.wheel_time_constant': 0.0})
    capsys.readouterr()
    assert main(['identify', str(bag), '--config', str(config), '--model',
                 'first_order']) == 0
    out, err = capsys.readouterr()
    assert 'base.wheel_time_constant' in out and 'at its bound (0)' in out
    assert 'wheel_time_constant is not identifiable' not in err
    assert '--model forced' in out and 'first_order' in out
    assert 'structure: first_order' in out
    rc, _, err = _identify(capsys, str(bag), '--model', 'third_order')
    assert rc == 2 and 'expected one of first_order' in err


def _closed_loop_bag(path: Path, values: dict, law: str, duration: float) -> Path:
    """``fsmc sim --out`` of a closed loop on the base (its disturbance off)."""
    config = load_config('real_base.yaml', {
        **COMMON, **values, 'kinematic.law': law, 'scenario.duration': duration,
        'disturbance.dv.amplitude': 0.0, 'disturbance.domega.amplitude': 0.0})
    file = path.parent / f'{path.name}.yaml'
    file.write_text(render_yaml(config), encoding='utf-8')
    assert main(['sim', '--config', str(file), '--out', str(path), '--json']) == 0
    return path


def test_validate_predicts_the_closed_loop(tmp_path: Path,
                                           capsys: pytest.CaptureFixture) -> None:
    """
    --validate: the closed loop simulated on the identified base against the measured run.

    A second-order base with a world drift: the coupled law keeps a steady error there,
    which the identified base predicts within 1.5x.
    """
    values = {**SECOND, 'base.drift_x': 0.03, 'base.drift_y': -0.02}
    bag, config = _excitation_bag(tmp_path / 'excite', values)
    run = _closed_loop_bag(tmp_path / 'closed', values, 'coupled', 40.0)
    capsys.readouterr()
    rc, got, err = _identify(capsys, str(bag), '--config', str(config), '--validate',
                             str(run))
    assert rc == 0, err
    assert got['structure'] == 'second_order+drift'
    (validation,) = got['validation']
    assert validation['bag'] == str(run) and validation['law'] == 'coupled'
    rows = validation['metrics']
    assert set(rows) == {'steady_position_error', 'convergence_time_before_s',
                         'max_abs_v_c', 'max_abs_omega_c'}
    steady = rows['steady_position_error']
    assert steady['measured'] > 0.01   # the drift leaves coupled off its path
    assert 1 / 1.5 <= steady['predicted'] / steady['measured'] <= 1.5, rows
    capsys.readouterr()
    assert main(['identify', str(bag), '--config', str(config), '--model',
                 'second_order+drift', '--validate', str(run)]) == 0
    out = capsys.readouterr().out
    assert 'predicted' in out and 'measured' in out and 'steady_position_error' in out
    assert main(['identify', str(bag), '--validate', str(bag)]) == 2   # not a closed loop
    err = capsys.readouterr().err
    assert err.startswith('fsmc: error: --validate') and len(err.strip().splitlines()) == 1


def test_a_closed_loop_log_warns(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """A bag of the controller running: the warning names its topic and advises to excite."""
    run = _closed_loop_bag(tmp_path / 'closed', {'base.wheel_time_constant': 0.08},
                           'offset_ism', 20.0)
    rc, got, err = _identify(capsys, str(run), '--model', 'first_order')
    assert rc == 0, err
    assert '/kinematic_controller/state' in got['closed_loop']
    line = [w for w in err.splitlines() if 'closed loop' in w]
    assert len(line) == 1 and 'excitation node' in line[0] and 'biased' in line[0]


def test_a_log_whose_commands_follow_the_odometry_warns_without_controller_topics() -> None:
    """
    Another controller's run (no fsmc topic): the commands answer the odometry, said.

    The excitation of the same base is not flagged.
    """
    from fsmc_ros.core.identify import CLOSED_LOOP_SHARE, command_feedback, identify, \
        VelocityLog
    from fsmc_ros.core.simulation import simulate
    config = load_config('real_base.yaml')
    d = simulate(config.with_values(scenario__duration=30.0, kinematic__law='coupled')).data
    closed = VelocityLog('run', d['t'], d['v_c'], d['omega_c'], d['v'], d['omega'], d['x'],
                         d['y'], d['theta'])
    assert max(command_feedback(closed)) > 3 * CLOSED_LOOP_SHARE
    got = identify([closed], config, model='first_order')
    assert 'commands follow the odometry' in got.closed_loop, got.closed_loop
    assert sum('closed loop' in w and 'biased' in w for w in got.warnings) == 1
    excitation = open_loop_log(config, Excitation(v_max=0.3, omega_max=0.6, duration=60.0,
                                                  seed=2))
    assert max(command_feedback(excitation)) < 0.7 * CLOSED_LOOP_SHARE
    assert identify([excitation], config, model='first_order').closed_loop == ''


# The paper's robot on MuJoCo, on wheel velocity servos behind base limits its 0.5 N m motors
# can follow (doc/physics.md): yaw acceleration 0.5 of their 1.67 rad/s^2.
PAPER_ON_SERVOS = ['-p', 'plant.actuation:=velocity', '-p', 'physics.servo_kp:=2',
                   '-p', 'physics.servo_kv:=0.2', '-p', 'physics.servo_torque_max:=0.5',
                   '-p', 'scenario.dt:=0.02', '-p', 'base.v_max:=0.4',
                   '-p', 'base.omega_max:=0.4', '-p', 'base.accel_v_max:=2.0',
                   '-p', 'base.accel_omega_max:=0.5']


def test_the_paper_robot_on_physics_is_identified_within_90_percent(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """A MuJoCo excitation log: second_order (its servo rings), fits >= 90 % on both axes."""
    config = ['--config', 'mujoco_paper_robot.yaml', *PAPER_ON_SERVOS]
    bag = tmp_path / 'excite'
    assert main(['sim', *config, '--excite', '1', '--out', str(bag)]) == 0
    rc, got, err = _identify(capsys, str(bag), *config)
    assert rc == 0, err
    assert got['structure'] == 'second_order', got['comparison']
    assert got['fit_percent_v'] >= 90.0 and got['fit_percent_omega'] >= 90.0, got
    lo, hi = got['intervals']['base.omega_damping']
    assert 0.1 < lo <= got['base.omega_damping'] <= hi < 0.7   # lightly damped: it rings


def test_an_added_parameter_is_judged_on_the_residuals_correlation() -> None:
    """
    A drift whose 95 % interval excludes 0 only for independent residuals is not significant.

    Residuals correlated over T hold dt / (2 T) as many independent samples: the interval is
    widened by sqrt(2 T / dt) (1 for white residuals); a MuJoCo skid steer's jitter (T about
    3 samples) made a spurious 1.3 cm/s world drift look significant on flat ground.
    """
    from fsmc_ros.core.identify import _Fit, _noise_of, _significant
    fit = _Fit('first_order+breakaway+drift', 2, {}, {
        'base.drift_x': [-0.001, 0.009], 'base.drift_y': [-0.020, -0.006],
        'base.omega_breakaway': [0.10, 0.12], 'base.omega_kinetic': [0.02, 0.04]}, [], [],
        [], 10)
    assert _significant(dataclasses.replace(fit, structure='first_order+drift'))
    assert not _significant(dataclasses.replace(fit, structure='first_order+drift',
                                                inflation=2.5))
    # the breakaway, far from 0, stays significant when widened
    assert _significant(dataclasses.replace(fit, structure='first_order+breakaway',
                                            inflation=2.5))
    dt = 0.02
    rng = np.random.default_rng(0)
    white = rng.normal(size=3000)
    assert _noise_of([white], dt, '').correlation_s == pytest.approx(dt / 2, abs=0.2 * dt)
    smooth3 = np.convolve(white, np.ones(6) / 6, 'same')   # correlated over about 3 samples
    t_int = _noise_of([smooth3], dt, '').correlation_s
    assert 2.0 * dt < t_int < 4.0 * dt


@pytest.mark.parametrize('robot, params', [
    ('mujoco_skid_steer.yaml', []), ('mujoco_paper_robot.yaml', PAPER_ON_SERVOS)],
    ids=['skid_steer', 'paper_robot'])
def test_validate_on_each_mujoco_robot_predicts_coupled_and_offset_ism(
        tmp_path: Path, capsys: pytest.CaptureFixture, robot: str, params: list) -> None:
    """
    --validate of 60 s closed-loop circles on MuJoCo: coupled within 1.5x, offset_ism 5 mm.

    The excitation log and both runs are the physics robot's (fsmc sim --excite,
    --controller), the predictions the identified base's.
    """
    config = ['--config', robot, *params]
    bag = tmp_path / 'excite'
    assert main(['sim', *config, '--excite', '1', '--out', str(bag)]) == 0
    laws = ('coupled', 'offset_ism')
    for law in laws:
        assert main(['sim', *config, '--trajectory', 'circle', '--duration', '60',
                     '--controller', law, '--out', str(tmp_path / law)]) == 0
    capsys.readouterr()
    # one fit, both runs predicted (--validate repeated), in the order given
    rc, got, err = _identify(capsys, str(bag), *config, '--validate', str(tmp_path / laws[0]),
                             '--validate', str(tmp_path / laws[1]))
    assert rc == 0, err
    assert [v['law'] for v in got['validation']] == list(laws)
    steady = {v['law']: v['metrics']['steady_position_error'] for v in got['validation']}
    print(robot, got['structure'], got['fit_percent_v'], got['fit_percent_omega'], steady)
    # the held-out fits of the issue, on both axes of both robots
    assert got['fit_percent_v'] >= 90.0 and got['fit_percent_omega'] >= 90.0, got['comparison']
    if robot == 'mujoco_skid_steer.yaml':
        # it speeds up more slowly while it turns, and its turn sticks and slips, breaking
        # loose gradually: the turn lag, the breakaway and its slip time are found
        assert got['structure'] == 'second_order+turn_lag+breakaway', got['comparison']
        for name in ('v_lag_per_turn', 'omega_breakaway', 'omega_slip_time'):
            lo, hi = got['intervals'][f'base.{name}']
            assert 0.0 < lo <= got[f'base.{name}'] <= hi, name
    c, o = steady['coupled'], steady['offset_ism']
    assert 1 / 1.5 <= c['predicted'] / c['measured'] <= 1.5, steady
    assert abs(o['predicted'] - o['measured']) <= 0.005, steady


@pytest.mark.parametrize('width', [1, 6], ids=['white', 'correlated'])
def test_the_intervals_allow_for_correlated_residuals(width: int) -> None:
    """
    Noise averaged over 6 samples (a contact's jitter): intervals widened by about sqrt(6).

    The covariance takes the residuals as independent; correlated over T (about 3 samples
    for a 6-sample average), they hold dt / (2 T) as many: the intervals widen by
    sqrt(2 T / dt), about 2.45, and the truth stays within them. White noise widens nothing.
    (The lag's interval is the lag's at the delay found: where correlated noise moves the
    delay by an internal step, the lag moves with it, by more than its interval.)
    """
    from fsmc_ros.core.identify import identify
    values = {**COMMON, 'base.wheel_time_constant': 0.08}
    config = load_config('real_base.yaml', values)
    log = open_loop_log(config, Excitation(v_max=0.4, omega_max=1.2, duration=40.0, seed=1))
    rng = np.random.default_rng(3)
    kernel = np.ones(width) / math.sqrt(width)   # the same spread, correlated over width
    noise = [np.convolve(rng.normal(0.0, s, len(log.t) + width - 1), kernel, 'valid')
             for s in NOISE]
    log = dataclasses.replace(log, v=log.v + noise[0], omega=log.omega + noise[1])
    got = identify([log], config, model='first_order', jobs=1)
    if width == 1:
        assert got.interval_inflation < 1.3
    else:
        assert 1.8 < got.interval_inflation < 3.2, got.interval_inflation
    assert abs(got.delay_total_s - 0.02) <= 0.02 / config.plant.substeps + 1e-9
    for key in ('base.v_gain', 'base.omega_gain', 'base.v_bias', 'base.omega_bias'):
        lo, hi = got.intervals[key]
        assert lo <= values[key] <= hi, (key, values[key], lo, hi)


FORKS: list[int] = []


def test_the_structures_fitted_side_by_side_equal_those_of_one_process() -> None:
    """
    identify's workers fit each structure from its parent's fit, as one process does.

    A stand-in fit (a function of the structure and its parent's values, and of the process
    it ran in) shows what runs where: first_order in this process, the rest in two forked
    workers, each from the fit of its parent.
    """
    import os
    from fsmc_ros.core.identify import _Fit, _fit_structures
    from fsmc_ros.core.structures import PARENT, STRUCTURES
    os.register_at_fork(after_in_parent=lambda: FORKS.append(os.getpid()))

    def fit_one(name: str, parent: _Fit | None) -> _Fit:
        depth = 0 if parent is None else parent.values['depth'] + 1
        assert (parent is None) == (name == 'first_order')
        assert parent is None or parent.structure == PARENT[name]
        return _Fit(name, depth, {'depth': depth, 'pid': os.getpid()}, {}, [], [], [], depth)
    order = list(STRUCTURES)
    serial = _fit_structures(order, fit_one, jobs=1)
    assert not FORKS
    side_by_side = _fit_structures(order, fit_one, jobs=2)
    assert len(FORKS) == 2   # a pool of two workers
    assert list(side_by_side) == list(serial) == order
    for name in order:
        assert side_by_side[name].values['depth'] == serial[name].values['depth']
        assert serial[name].values['pid'] == os.getpid()
        in_parent = side_by_side[name].values['pid'] == os.getpid()
        assert in_parent == (name == 'first_order'), name
    # one chain (--model) stays in this process
    chain = _fit_structures(['first_order', 'second_order', 'second_order+drift'], fit_one, 2)
    assert len(FORKS) == 2 and {f.values['pid'] for f in chain.values()} == {os.getpid()}


SIDE_BY_SIDE_UNDER_A_SIGTERM_HANDLER = '''
import signal, sys
from fsmc_ros.core.identify import _Fit, _fit_structures
from fsmc_ros.core.structures import STRUCTURES
signal.signal(signal.SIGTERM, signal.SIG_IGN)   # a caller's (a node's, a command's)


def fit_one(name, parent):
    return _Fit(name, 0, {}, {}, [], [], [], 0)
fits = _fit_structures(list(STRUCTURES), fit_one, 2)
print(len(fits))
'''


def test_the_structures_fitted_side_by_side_return_under_a_callers_sigterm_handler() -> None:
    """
    A caller's SIGTERM disposition, inherited by the forked workers, does not keep them alive.

    Under load the suite once hung there: a pool ended by terminate() waited for a worker
    that ignored SIGTERM, blocked on the queue lock that terminate() holds.
    """
    import subprocess
    import sys
    from fsmc_ros.core.structures import STRUCTURES
    out = subprocess.run([sys.executable, '-c', SIDE_BY_SIDE_UNDER_A_SIGTERM_HANDLER],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == [str(len(STRUCTURES))]
