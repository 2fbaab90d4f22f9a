"""``fsmc identify``: the velocity base recovered from closed-loop bags of ``fsmc sim``."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from fsmc_ros import topics as tp
from fsmc_ros.bag import cdr
from fsmc_ros.bag.writer import BagWriter, default_qos
from fsmc_ros.cli import main
from fsmc_ros.core.config import load_config
from fsmc_ros.core.excitation import Excitation, open_loop_log
from fsmc_ros.core.identify import identify
from fsmc_ros.core.structures import STRUCTURES

DT = 0.02
# Known bases: (trajectory, delay [s], lag [s], v_gain, omega_gain, v_bias, omega_bias)
DRAWS = [
    ('figure8', 0.045, 0.08, 0.90, 0.70, 0.02, -0.05),
    ('circle', 0.030, 0.12, 1.10, 0.60, -0.03, 0.08),
    ('figure8', 0.020, 0.05, 1.00, 0.85, 0.00, 0.03),
    ('circle', 0.065, 0.04, 0.95, 0.50, 0.01, -0.02),
    ('figure8', 0.080, 0.15, 1.05, 0.95, -0.02, 0.00),
    ('circle', 0.010, 0.10, 0.85, 0.75, 0.04, 0.05),
]


def _sim_bag(path: Path, traj: str, delay: float, lag: float, g_v: float, g_w: float,
             b_v: float, b_w: float, duration: float = 30.0, odometry: str = 'truth',
             disturbance: bool = False) -> Path:
    """Write ``fsmc sim --config real_base.yaml --out`` with this base (no disturbance)."""
    steps = int(delay / DT + 1e-9)
    config = path.parent / f'{path.name}.yaml'
    config.write_text(
        '/**:\n  ros__parameters:\n    base:\n'
        f'      delay_steps: {steps}\n      delay: {delay - steps * DT:.6f}\n'
        f'      wheel_time_constant: {lag}\n      v_gain: {g_v}\n      omega_gain: {g_w}\n'
        f'      v_bias: {b_v}\n      omega_bias: {b_w}\n      odometry: {odometry}\n'
        # the closed loop's disturbance (30-32 s) is not in the model: off for these bags
        + ('' if disturbance else
           '    disturbance:\n      dv: {amplitude: 0.0}\n      domega: {amplitude: 0.0}\n'),
        encoding='utf-8')
    rc = main(['sim', '--config', str(_merged(config)), '--trajectory', traj,
               '--duration', str(duration), '--out', str(path), '--json'])
    assert rc == 0
    return path


def _merged(extra: Path) -> Path:
    """real_base.yaml with the values of ``extra`` on top, as one file."""
    from fsmc_ros.core.config import render_yaml, values_from_yaml_text
    values = values_from_yaml_text(extra.read_text(encoding='utf-8'))
    out = extra.with_suffix('.full.yaml')
    out.write_text(render_yaml(load_config('real_base.yaml', values)), encoding='utf-8')
    return out


@pytest.fixture(scope='module')
def bags(tmp_path_factory: pytest.TempPathFactory) -> list[tuple[Path, tuple]]:
    """The six closed-loop bags of known bases."""
    root = tmp_path_factory.mktemp('identify')
    return [(_sim_bag(root / f'run{i}', *draw), draw) for i, draw in enumerate(DRAWS)]


def _identify(capsys: pytest.CaptureFixture, *args: str) -> tuple[int, dict, str]:
    capsys.readouterr()
    rc = main(['identify', *args, '--json'])
    out, err = capsys.readouterr()
    return rc, (json.loads(out) if rc == 0 else {}), err


def test_recovers_known_bases(bags: list, capsys: pytest.CaptureFixture) -> None:
    """
    Delay within one odometry step, lag within 20 %, gains within 5 %, fits >= 95 %.

    The first bag of each trajectory goes through the structure selection (first_order
    chosen); the others are fitted as first_order (``--model``), the selection's own tests
    being test_identify_structures.py.
    """
    for i, (bag, (traj, delay, lag, g_v, g_w, b_v, b_w)) in enumerate(bags):
        rc, got, err = _identify(capsys, str(bag), *(() if i < 2 else (
            '--model', 'first_order')))
        assert rc == 0, err
        assert got['structure'] == 'first_order', got['comparison']
        assert len(got['comparison']) == (len(STRUCTURES) if i < 2 else 1)
        total = got['base.delay_steps'] * DT + got['base.delay']
        assert abs(total - delay) <= DT, (traj, total, delay)
        assert abs(got['delay_total_s'] - total) < 1e-9
        assert abs(got['base.wheel_time_constant'] - lag) <= 0.2 * lag, (traj, got)
        assert abs(got['base.v_gain'] - g_v) <= 0.05 * g_v, (traj, got)
        assert abs(got['base.omega_gain'] - g_w) <= 0.05 * g_w, (traj, got)
        assert abs(got['base.v_bias'] - b_v) <= 0.01
        assert abs(got['base.omega_bias'] - b_w) <= 0.02
        assert got['fit_percent_v'] >= 95.0 and got['fit_percent_omega'] >= 95.0, got
        assert got['wheel_separation_multiplier'] == pytest.approx(1.0 / got['base.omega_gain'])
        assert got['samples'] == 1501
        lo, hi = got['intervals']['base.omega_gain']
        assert lo <= got['base.omega_gain'] <= hi
        assert got['observed.v_max'] > 0.1


def _write_log(path: Path, t: np.ndarray, v_cmd: np.ndarray, w_cmd: np.ndarray,
               x: np.ndarray, y: np.ndarray, th: np.ndarray, v: np.ndarray, w: np.ndarray,
               topics: tuple[str, ...] = (tp.ODOM, tp.CMD_VEL)) -> Path:
    """Write /odom (Odometry) and /cmd_vel (Twist, unstamped) with the package's bag writer."""
    with BagWriter(path) as bag:
        for topic in topics:
            bag.add_topic(topic, 'geometry_msgs/msg/Twist' if topic == tp.CMD_VEL
                          else tp.TYPES[topic], [default_qos()])
        for k in range(len(t)):
            ns = int(round(t[k] * 1e9))
            if tp.ODOM in topics:
                msg = cdr.zero_message(tp.TYPES[tp.ODOM])
                msg['header'] = {'stamp': {'sec': ns // 10 ** 9, 'nanosec': ns % 10 ** 9},
                                 'frame_id': 'odom'}
                msg['pose']['pose']['position'] = {'x': x[k], 'y': y[k], 'z': 0.0}
                msg['pose']['pose']['orientation'] = {'x': 0.0, 'y': 0.0,
                                                      'z': math.sin(0.5 * th[k]),
                                                      'w': math.cos(0.5 * th[k])}
                msg['twist']['twist']['linear']['x'] = v[k]
                msg['twist']['twist']['angular']['z'] = w[k]
                bag.write(tp.ODOM, cdr.encode(tp.TYPES[tp.ODOM], msg), ns, ns)
            if tp.CMD_VEL in topics:
                cmd = {'linear': {'x': v_cmd[k], 'y': 0.0, 'z': 0.0},
                       'angular': {'x': 0.0, 'y': 0.0, 'z': w_cmd[k]}}
                bag.write(tp.CMD_VEL, cdr.encode('geometry_msgs/msg/Twist', cmd), ns, ns)
    return path


def _second_order_bag(path: Path, zeta: float = 0.15, wn: float = 5.0) -> Path:
    """A base whose wheel loop is second order (underdamped), which the model lacks."""
    ex = Excitation(v_max=0.3, omega_max=1.0, duration=40.0, seed=3)
    t = np.arange(int(40.0 / DT) + 1) * DT
    v_cmd, w_cmd = ex.commands(t)
    h = DT / 20
    state = np.zeros(4)  # v, v', omega, omega'
    x = y = th = 0.0
    rows = []
    for k in range(len(t)):
        rows.append((x, y, th, state[0], state[2]))
        for _ in range(20):
            for i, u in ((0, v_cmd[k]), (2, w_cmd[k])):
                acc = wn * wn * (u - state[i]) - 2.0 * zeta * wn * state[i + 1]
                state[i] += h * state[i + 1]
                state[i + 1] += h * acc
            x += h * math.cos(th) * state[0]
            y += h * math.sin(th) * state[0]
            th += h * state[2]
    xs, ys, ths, vs, ws = (np.array(c) for c in zip(*rows))
    return _write_log(path, t, v_cmd, w_cmd, xs, ys, ths, vs, ws)


def test_second_order_base_reports_its_lower_fit(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture) -> None:
    """
    A wheel loop first_order lacks: below 80 %, a warning says so, file written.

    Chosen by the data, the second-order structure represents it (test_identify_structures).
    """
    bag = _second_order_bag(tmp_path / 'second_order')
    out = tmp_path / 'identified.yaml'
    config = tmp_path / 'truth.yaml'
    config.write_text('/**:\n  ros__parameters:\n    base:\n      odometry: truth\n',
                      encoding='utf-8')
    rc, got, err = _identify(capsys, str(bag), '--config', str(config), '--out', str(out),
                             '--model', 'first_order')
    assert rc == 0, err
    assert min(got['fit_percent_v'], got['fit_percent_omega']) < 80.0, got
    assert any('held-out' in w and '< 80 %' in w for w in got['warnings'])
    assert 'fsmc: warning: fit of' in err
    assert out.exists()


def test_written_file_loads_in_sim_and_tune(bags: list, tmp_path: Path,
                                            capsys: pytest.CaptureFixture) -> None:
    """IDENTIFIED.yaml is a full config: velocity model, dt = odometry period, fitted base."""
    bag, draw = bags[1]
    out = tmp_path / 'identified.yaml'
    rc, got, err = _identify(capsys, str(bag), '--out', str(out), '--model', 'first_order')
    assert rc == 0, err
    config = load_config(str(out))
    assert config.plant.model == 'velocity'
    assert config.scenario.dt == pytest.approx(DT)
    assert config.base.omega_gain == pytest.approx(got['base.omega_gain'])
    assert config.base.wheel_time_constant == pytest.approx(got['base.wheel_time_constant'])
    assert main(['sim', '--config', str(out), '--duration', '5', '--json']) == 0
    capsys.readouterr()
    # fsmc sim replays the log's commands open loop through the identified base: the fit of
    # the identified model is high, that of a base with a 4x lag is lower
    assert main(['sim', '--config', str(out), '--replay', str(bag), '--json']) == 0
    replay = json.loads(capsys.readouterr().out)
    assert replay['fit_percent_v'] >= 95.0 and replay['fit_percent_omega'] >= 95.0
    slow = 4.0 * config.base.wheel_time_constant
    assert main(['sim', '--config', str(out), '-p', f'base.wheel_time_constant:={slow}',
                 '--replay', str(bag), '--json']) == 0
    worse = json.loads(capsys.readouterr().out)
    assert worse['fit_percent_v'] < replay['fit_percent_v'] - 5.0
    tuned = tmp_path / 'tuned.yaml'
    assert main(['tune', '--config', str(out), '--budget', '5', '--runs', '2',
                 '--validation-runs', '2', '--jobs', '1', '--no-progress', '--out',
                 str(tuned), '--json']) == 0
    assert load_config(str(tuned)).base.omega_gain == pytest.approx(got['base.omega_gain'])


def test_plots_and_table(bags: list, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """--plots writes the overlays; the table prints each parameter with its interval."""
    bag, _ = bags[0]
    capsys.readouterr()
    assert main(['identify', str(bag), '--plots', str(tmp_path / 'plots')]) == 0
    out = capsys.readouterr().out
    assert 'base.omega_gain' in out and 'fit on the held-out last third' in out
    assert sorted(p.suffix for p in (tmp_path / 'plots').iterdir()) == ['.pdf', '.png']


def test_refuses_constant_commands(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """A log without excitation of an axis is one line naming the axis, exit 2."""
    t = np.arange(1000) * DT
    v_cmd = np.full_like(t, 0.2)
    w_cmd = 0.5 * np.sin(t)
    zero = np.zeros_like(t)
    bag = _write_log(tmp_path / 'constant', t, v_cmd, w_cmd, 0.2 * t, zero, zero, v_cmd,
                     w_cmd)
    rc, _, err = _identify(capsys, str(bag))
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('fsmc: error: the v axis cannot be')
    assert 'constant' in lines[0]
    fast = _write_log(tmp_path / 'fast', t, np.full_like(t, 0.5), w_cmd, 0.5 * t, zero, zero,
                      np.full_like(t, 0.5), w_cmd)   # one speed from the first sample on
    rc, _, err = _identify(capsys, str(fast))
    assert rc == 2 and 'the v axis cannot be identified' in err
    short = _write_log(tmp_path / 'short', t[:50], zero[:50], w_cmd[:50], zero[:50],
                       zero[:50], zero[:50], zero[:50], w_cmd[:50])
    rc, _, err = _identify(capsys, str(short))
    assert rc == 2 and 'too short' in err and len(err.strip().splitlines()) == 1


def test_refuses_saturated_commands(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """Commands always beyond the base's limiter cannot identify that axis."""
    t = np.arange(1000) * DT
    v_cmd = 0.3 * np.sin(t)
    w_cmd = np.where(np.sin(3 * t) > 0, 5.0, 6.0)  # always above omega_max = 1.5
    zero = np.zeros_like(t)
    bag = _write_log(tmp_path / 'saturated', t, v_cmd, w_cmd, zero, zero, zero, v_cmd, zero)
    rc, _, err = _identify(capsys, str(bag), '--config', 'real_base.yaml')
    assert rc == 2
    assert 'the omega axis cannot be identified' in err and 'saturated' in err


def test_refuses_missing_topic(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """A bag without /cmd_vel names the topics it has; --remap names the bag's topic."""
    t = np.arange(200) * DT
    zero = np.zeros_like(t)
    bag = _write_log(tmp_path / 'odom_only', t, zero, zero, zero, zero, zero, zero, zero,
                     topics=(tp.ODOM,))
    rc, _, err = _identify(capsys, str(bag))
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert 'no /cmd_vel topic' in err and 'the bag has: /odom' in err
    rc, _, err = _identify(capsys, str(bag), '--remap', '/odom:=/base/odom')
    assert rc == 2 and '/base/odom (for /odom)' in err


def test_excitation_sequence_and_open_loop_log() -> None:
    """The sequence is seeded, within its limits, zero after it; a log of it identifies."""
    ex = Excitation(v_max=0.25, omega_max=0.8, duration=30.0, seed=7)
    t = np.arange(0.0, 31.0, DT)
    v, w = ex.commands(t)
    assert np.max(np.abs(v)) <= 0.25 + 1e-12 and np.max(np.abs(w)) <= 0.8 + 1e-12
    assert v[-1] == 0.0 and w[-1] == 0.0
    again = Excitation(v_max=0.25, omega_max=0.8, duration=30.0, seed=7).commands(t)
    assert np.array_equal(again[0], v)
    assert not np.array_equal(Excitation(0.25, 0.8, 30.0, seed=8).commands(t)[0], v)
    config = load_config('real_base.yaml', {'base.odometry': 'truth', 'base.delay_steps': 2,
                                            'base.wheel_time_constant': 0.1,
                                            'base.omega_gain': 0.6})
    result = identify([open_loop_log(config, ex)], config, model='first_order')
    assert result.parameters['base.delay_steps'] == 2
    assert result.parameters['base.omega_gain'] == pytest.approx(0.6, rel=0.01)
    assert result.fit_percent_omega > 99.0


def test_residual_noise_of_a_jittering_base(tmp_path: Path) -> None:
    """
    The model's own error: a base with band-limited noise on v and omega gives it back.

    RMS within 30 %, bandwidth within 2x (from the constant commands of the excitation's steps,
    once the model settled); a base without it gives none; the prediction with it is the
    median over the seeds with their spread; identified.yaml keeps it in a section the config
    loader ignores.
    """
    from fsmc_ros.core.base import VelocityBase
    from fsmc_ros.core.config import render_yaml
    from fsmc_ros.core.disturbance import Disturbance
    from fsmc_ros.studies.calibration import predict, predict_residual
    ex = Excitation(v_max=0.3, omega_max=0.9, duration=40.0, seed=3)
    config = load_config('real_base.yaml', {'base.odometry': 'truth',
                                            'base.wheel_time_constant': 0.1})
    noise = {}
    for channel, rms, seed in (('dv', 0.01, 1), ('domega', 0.02, 2)):
        noise.update({f'disturbance__{channel}__shape': 'noise',
                      f'disturbance__{channel}__amplitude': rms,
                      f'disturbance__{channel}__bandwidth': 3.0,
                      f'disturbance__{channel}__seed': seed,
                      f'disturbance__{channel}__start': 0.0,
                      f'disturbance__{channel}__end': math.inf})
    true = config.with_values(**noise)
    base = VelocityBase(true.robot, true.base, true.plant, Disturbance(true.disturbance), DT)
    # the residual's estimate is the subject, not the structure: first_order, the truth's
    result = identify([open_loop_log(config, ex, base=base)], config, model='first_order')
    got = result.residual
    assert got['v'].source == got['omega'].source == 'steady'
    assert got['v'].rms == pytest.approx(0.01, rel=0.3)
    assert got['omega'].rms == pytest.approx(0.02, rel=0.3)
    for axis in ('v', 'omega'):
        assert 1.5 <= got[axis].bandwidth <= 6.0, got[axis]
    assert result.to_dict()['residual']['omega']['rms'] == got['omega'].rms
    clean = identify([open_loop_log(config, ex)], config, model='first_order').residual
    assert clean['v'].rms < 1e-4 and clean['omega'].rms < 1e-4
    # the validation run predicted with it: each seed its own noise, the median reported
    free, _ = predict(result.config, 20.0)
    noisy = predict_residual(result.config, 20.0, result, seeds=3)
    steady = noisy['steady']
    assert len(set(steady)) == 3 and noisy['metrics']['steady_position_error'] == sorted(
        steady)[1]
    assert noisy['spread']['steady_position_error'] == [min(steady), max(steady)]
    assert noisy['metrics']['steady_position_error'] > free['steady_position_error']
    out = tmp_path / 'identified.yaml'
    out.write_text(render_yaml(result.config, 'test') + result.residual_yaml(), encoding='utf-8')
    assert 'identified_residual:' in out.read_text() and load_config(str(out)) == result.config


@pytest.mark.graph
def test_excitation_node_watchdogs(monkeypatch: pytest.MonkeyPatch) -> None:
    """The node holds the base until /odom, follows the sequence, stops outside the radius."""
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_DOMAIN_ID', '45')
    import rclpy
    from nav_msgs.msg import Odometry
    from fsmc_ros.nodes.excitation import ExcitationNode
    rclpy.init(args=['--ros-args', '-p', 'radius:=0.5', '-p', 'v_max:=0.2', '-p', 'seed:=4'])
    try:
        node = ExcitationNode()
        sent: list[tuple[float, float]] = []
        monkeypatch.setattr(node, '_publish', lambda v, w, now: sent.append((v, w)))
        node.on_timer()
        assert sent == [(0.0, 0.0)] and not node.exit_requested   # no /odom yet
        odom = Odometry()
        odom.pose.pose.orientation.w = 1.0
        node.on_odom(odom)
        node.on_timer()
        assert sent[-1] != (0.0, 0.0) and abs(sent[-1][0]) <= 0.2
        odom.pose.pose.position.x = 0.6
        node.on_odom(odom)
        node.on_timer()
        assert sent[-1] == (0.0, 0.0) and node.exit_requested
        assert 'radius' in node.stop_reason and node.finish() == 1
        node.exit_requested = False
        node.last_odom_ns -= int(1e9)   # /odom a second old
        node.position = (0.0, 0.0)
        node.on_timer()
        assert node.exit_requested and node.stop_reason == '/odom is stale'
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_wheel_odometry_of_real_base(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """
    real_base.yaml as shipped (1024-tick encoders): delay and lag; the rest is not seen.

    Wheel odometry does not see what the ground does (gains, biases): reported as not
    identifiable, kept neutral, and a warning says so.
    """
    bag = _sim_bag(tmp_path / 'encoders', 'figure8', 0.02, 0.05, 1.0, 1.0, 0.0, 0.0,
                   duration=40.0, odometry='encoders', disturbance=True)
    rc, got, err = _identify(capsys, str(bag))
    assert rc == 0, err
    assert abs(got['delay_total_s'] - 0.02) <= DT
    assert abs(got['base.wheel_time_constant'] - 0.05) <= 0.01
    assert got['fit_percent_v'] >= 90.0 and got['fit_percent_omega'] >= 80.0, got
    assert {'v_gain', 'omega_gain', 'v_bias', 'icr_offset'} <= set(got['not_identifiable'])
    assert got['base.omega_gain'] == 1.0 and 'wheel odometry' in err


def test_disturbance_window_is_left_out(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """The recorded config's dv, d_omega window (30-32 s) is excluded: the fit stays exact."""
    bag = _sim_bag(tmp_path / 'disturbed', 'circle', 0.04, 0.08, 0.9, 0.7, 0.0, 0.0,
                   duration=40.0, disturbance=True)
    rc, got, err = _identify(capsys, str(bag), '--model', 'first_order')
    assert rc == 0, err
    assert abs(got['base.omega_gain'] - 0.7) <= 0.01 and abs(got['base.v_gain'] - 0.9) <= 0.01
    assert got['fit_percent_v'] >= 95.0 and got['fit_percent_omega'] >= 95.0


def test_skid_steer_deadband_and_icr(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """A skid steer: turn deadband and ICR offset from a truth odometry, the delay still."""
    extra = tmp_path / 'skid.yaml'
    extra.write_text('/**:\n  ros__parameters:\n    base:\n      omega_gain: 0.6\n'
                     '      icr_offset: 0.1\n      omega_stiction: 0.05\n      v_bias: 0.01\n'
                     '      odometry: truth\n    disturbance:\n      dv: {amplitude: 0.0}\n'
                     '      domega: {amplitude: 0.0}\n', encoding='utf-8')
    bag = tmp_path / 'skid'
    assert main(['sim', '--config', str(_merged(extra)), '--trajectory', 'figure8',
                 '--duration', '30', '--out', str(bag), '--json']) == 0
    # a deadband is first_order's (the breakaway structures replace it by the stick-slip)
    rc, got, err = _identify(capsys, str(bag), '--model', 'first_order')
    assert rc == 0, err
    assert abs(got['delay_total_s'] - 0.02) <= 1e-9   # real_base: one step
    assert got['base.omega_stiction'] == pytest.approx(0.05, abs=0.005)
    assert got['base.icr_offset'] == pytest.approx(0.1, abs=0.005)
    assert got['wheel_separation_multiplier'] == pytest.approx(1 / 0.6, rel=0.01)


def test_sim_excite_bags_identified_together(tmp_path: Path,
                                             capsys: pytest.CaptureFixture) -> None:
    """``fsmc sim --excite SEED --out BAG``: two seeds of one base, fitted as one."""
    extra = tmp_path / 'base.yaml'
    extra.write_text('/**:\n  ros__parameters:\n    base:\n      delay_steps: 2\n'
                     '      wheel_time_constant: 0.1\n      v_gain: 0.9\n      omega_gain: 0.55\n'
                     '      odometry: truth\n    scenario:\n      duration: 20.0\n',
                     encoding='utf-8')
    config = _merged(extra)
    bags = [tmp_path / f'excite{seed}' for seed in (1, 2)]
    for seed, bag in enumerate(bags, 1):
        assert main(['sim', '--config', str(config), '--excite', str(seed), '--out',
                     str(bag)]) == 0
    rc, got, err = _identify(capsys, *map(str, bags), '--model', 'first_order')
    assert rc == 0, err
    assert got['samples'] == 2 * 1001
    assert got['base.delay_steps'] == 2 and got['base.delay'] == 0.0
    assert got['base.omega_gain'] == pytest.approx(0.55, rel=1e-3)
    assert got['base.wheel_time_constant'] == pytest.approx(0.1, rel=1e-3)
    capsys.readouterr()
    assert main(['sim', '--config', 'paper.yaml', '--excite', '1', '--out',
                 str(tmp_path / 'torque')]) == 2
    assert 'velocity base' in capsys.readouterr().err
