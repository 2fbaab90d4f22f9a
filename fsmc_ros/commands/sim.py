"""``fsmc sim``, ``fsmc table1`` and ``fsmc params``: offline runs and the parameter list."""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from fsmc_ros.commands.report import (add_param_arg, config_of, fmt, overrides_of,
                                      report_run, scenario_options, UsageError)
from fsmc_ros.core.config import load_config
from fsmc_ros.core.paper import PAPER_INITIAL_ERROR, PAPER_TABLE1, TABLE1_KEYS
from fsmc_ros.core.params import Config, LAWS
from fsmc_ros.core.trajectory import PAPER_PATHS, PATHS


def cmd_sim(args: argparse.Namespace) -> int:
    """Run one offline simulation and print its metrics."""
    from fsmc_ros.core.simulation import run_warnings
    from fsmc_ros.physics.simulation import simulate
    config = config_of(args, scenario_options(args))
    if getattr(args, 'excite', None) is not None:
        return _sim_excite(args, config)
    if getattr(args, 'constant', None) is not None:
        return _sim_constant(args, config)
    if getattr(args, 'replay', None):
        return _sim_replay(args, config)
    if getattr(args, 'path', None):
        return _sim_path(args, config)
    from fsmc_ros.core import compiled
    with compiled.one_run():   # a short run finishes sooner than numba loads
        result = simulate(config)
        out = getattr(args, 'out', None)
        if out:
            from fsmc_ros.bag.simbag import write_sim_bag
            write_sim_bag(result, out)
        metrics = result.metrics()
    for line in run_warnings(result, metrics):
        print(f'fsmc: warning: {line}', file=sys.stderr)
    report_run('fsmc sim', config, metrics, args.json, bag=out,
               trajectory=result.trajectory, reference=result.reference,
               plant_model=config.plant.model, time_scale=result.time_scale.scale)
    return 0


def _report_line(args: argparse.Namespace, line: dict[str, Any], text: str) -> int:
    """Print ``line`` as JSON with --json, else ``text``; return the exit code 0."""
    print(json.dumps(line, sort_keys=True) if args.json else text)
    return 0


def _velocity_only(config: Config, option: str, example: str, physics: bool = False) -> None:
    """Refuse ``option`` with one line unless the config is a velocity base."""
    if config.plant.model == 'velocity' or (physics and config.plant.commands_velocity):
        return
    also = ' or mujoco with plant.actuation: velocity' if physics else ''
    raise UsageError(f'{option} needs a velocity base (plant.model: velocity{also}, e.g. '
                     f'{example})')


def _sim_replay(args: argparse.Namespace, config: Config) -> int:
    """``fsmc sim --config IDENTIFIED.yaml --replay BAG``: the log's commands, open loop."""
    from fsmc_ros.analysis.run import load_velocity_log
    from fsmc_ros.core.identify import replay_log
    _velocity_only(config, '--replay', 'a config written by fsmc identify --out')
    log, _ = load_velocity_log(args.replay)
    if len(log.t) < 2:
        raise UsageError(f'--replay {args.replay}: fewer than two odometry samples')
    run = replay_log(config, log)
    line = {'bag': args.replay, 'fit_percent_v': run['fit_percent_v'],
            'fit_percent_omega': run['fit_percent_omega'], 'samples': run['samples'],
            'dt': log.dt}
    return _report_line(args, line, (
        f"fsmc sim --replay: {args.replay}: its /cmd_vel open loop through the base of the "
        f"config, {run['samples']} samples at {log.dt * 1000:g} ms: fit v "
        f"{run['fit_percent_v']:.1f} %, omega {run['fit_percent_omega']:.1f} %"))


def _sim_excite(args: argparse.Namespace, config: Config) -> int:
    """``fsmc sim --excite SEED --out BAG``: the base open loop on the excitation sequence."""
    from fsmc_ros.bag.simbag import write_velocity_log
    from fsmc_ros.core.excitation import Excitation, open_loop_log
    _velocity_only(config, '--excite', '--config real_base.yaml', physics=True)
    if not getattr(args, 'out', None):
        raise UsageError('--excite writes an identification bag: give --out BAG')
    margin = 0.8   # of the controller's limits, as a safe sequence on a robot would be
    excitation = Excitation(v_max=margin * min(config.limits.v_max, config.base.v_max),
                            omega_max=margin * min(config.limits.omega_max,
                                                   config.base.omega_max),
                            duration=config.scenario.duration, seed=int(args.excite))
    log = open_loop_log(config, excitation, base=_open_loop_plant(config))
    write_velocity_log(log, config, args.out)
    line = {'bag': args.out, 'excitation_seed': int(args.excite), 'samples': len(log.t),
            'v_max': excitation.v_max, 'omega_max': excitation.omega_max,
            'duration': excitation.duration}
    return _report_line(args, line, (
        f'fsmc sim --excite: wrote {args.out}: the base open loop on excitation seed '
        f'{line["excitation_seed"]} ({len(log.t)} samples, |v| <= {excitation.v_max:.3g} m/s, '
        f'|omega| <= {excitation.omega_max:.3g} rad/s)'))


def _open_loop_plant(config: Config) -> Any:
    """Return the MuJoCo plant of an open-loop run, undisturbed (None: the base model's)."""
    if config.plant.model != 'mujoco':
        return None
    from fsmc_ros.physics.simulation import make_plant
    return make_plant(config.with_values(**{f'disturbance__{ch}__shape': 'none' for ch in
                                            ('dv', 'domega', 'r_v', 'r_omega')}))


def _sim_constant(args: argparse.Namespace, config: Config) -> int:
    """``fsmc sim --constant V W``: the base's response to a constant command, open loop."""
    from fsmc_ros.core.excitation import ConstantCommand, open_loop_log, response_summary
    _velocity_only(config, '--constant', '--config config/mujoco_skid_steer.yaml',
                   physics=True)
    v_cmd, w_cmd = (float(x) for x in args.constant)
    if not all(map(math.isfinite, (v_cmd, w_cmd))):
        raise UsageError('--constant V W: expected two finite numbers [m/s, rad/s]')
    command = ConstantCommand(v_cmd, w_cmd, config.scenario.duration)
    log = open_loop_log(config, command, 'constant', base=_open_loop_plant(config))
    if getattr(args, 'out', None):
        from fsmc_ros.bag.simbag import write_velocity_log
        write_velocity_log(log, config, args.out)
    line = response_summary(log, v_cmd, w_cmd)
    line.update({'duration': config.scenario.duration, 'plant_model': config.plant.model})
    return _report_line(args, line, (
        f'fsmc sim --constant {v_cmd:g} {w_cmd:g}: {config.plant.model} plant, '
        f'{config.scenario.duration:g} s open loop; over its second half: v '
        f"{line['v_mean']:.4g} m/s (x{line['v_over_command']:.3g} the command, peak to peak "
        f"{line['v_peak_to_peak']:.3g}), omega {line['omega_mean']:.4g} rad/s "
        f"(x{line['omega_over_command']:.3g}, std {line['omega_std']:.3g}, peak to peak "
        f"{line['omega_peak_to_peak']:.3g}, swing period {line['omega_swing_period_s']:.3g} s)"))


def _sim_path(args: argparse.Namespace, config: Config) -> int:
    """``fsmc sim --path FILE``: follow the route from its start until settled at the goal."""
    from fsmc_ros.core.path import load_waypoints, path_reference_from_config
    from fsmc_ros.physics.simulation import simulate_path
    reference = path_reference_from_config(load_waypoints(args.path), config)
    run = simulate_path(config, reference, duration=args.duration)
    duration = float(run.result.t[-1])
    out = getattr(args, 'out', None)
    if out:
        from fsmc_ros.bag.simbag import write_sim_bag
        write_sim_bag(run.result, out, route=reference)
    report_run('fsmc sim', config.with_values(scenario__duration=duration), run.metrics(),
               args.json, bag=out, trajectory='path', reference='consistent',
               path=str(args.path), goal_reached=run.status.message() or None)
    return 0


def table1_rows(config_path: str | None, reference: str, dt: float | None = None,
                params: dict[str, Any] | None = None) -> dict[str, dict[str, Any]]:
    """Metrics of the paper's three scenarios in one reference form (``params``: -p values)."""
    from fsmc_ros.core.config import apply_overrides
    from fsmc_ros.physics.simulation import simulate
    base = load_config(config_path)
    rows = {}
    for name in PAPER_PATHS:
        overrides = {'scenario.trajectory': name, 'scenario.reference': reference,
                     'scenario.initial_error': list(PAPER_INITIAL_ERROR[name])}
        if dt is not None:
            overrides['scenario.dt'] = dt
        config = apply_overrides(apply_overrides(base, overrides, 'options'), params, '-p')
        rows[name] = simulate(config).metrics()
    return rows


# What table1 sets in each row itself: -p of them is refused, with the way to set them.
TABLE1_FIXED = {key: f'table1 sets it in each row (the paper\'s three scenarios){how}; '
                'fsmc sim runs one scenario of your own'
                for key, how in (('scenario.trajectory', ''), ('scenario.initial_error', ''),
                                 ('scenario.reference', ': --reference picks the form'))}


def cmd_table1(args: argparse.Namespace) -> int:
    """Reproduce Table 1 in both reference forms, beside the paper's."""
    forms = ['paper', 'consistent'] if args.reference == 'both' else [args.reference]
    config_of(args, fixed=TABLE1_FIXED)   # the file and -p checked once, before any run
    params = overrides_of(args)
    results = {form: table1_rows(args.config, form, args.dt, params) for form in forms}
    if args.json:
        print(json.dumps({'paper': {k: dict(zip(
            TABLE1_KEYS, v)) for k, v in PAPER_TABLE1.items()},
            **results}, sort_keys=True))
        return 0
    labels = ('Convergence time before disturbances (s)',
              'Convergence time after disturbances (s)',
              'Mean position error of x_e (m)', 'Mean position error of y_e (m)',
              'Mean orientation error of theta_e (rad)')
    keys = TABLE1_KEYS

    def table(title: str, cells: dict[str, list[Any]]) -> None:
        print(title)
        print(f"  {'':<42}" + ''.join(f'{n:>11}' for n in PAPER_PATHS))
        for i, label in enumerate(labels):
            digits = 1 if i < 2 else 4
            cols = ''.join(f'{fmt(cells[n][i], digits):>11}' for n in PAPER_PATHS)
            print(f'  {label:<42}' + cols)
        print()

    table('Table 1 of the paper', {n: list(v) for n, v in PAPER_TABLE1.items()})
    for form, rows in results.items():
        table(f'Reproduced, {form} reference (fsmc_ros)',
              {n: [rows[n][k] for k in keys] for n in PAPER_PATHS})
    print('Definitions: convergence time = first time after which |(x_e, y_e)| stays below '
          '0.05 m ("before": on [0, 4 s); "after": absolute time from t = 4 s to the end); '
          'mean error = mean of |e| over all N samples, eq. (62).')
    print('Reference forms: paper = theta_r = omega_r t with constant v_r, omega_r as printed; '
          'consistent = heading and velocities from the path derivatives (DESIGN.md §3).')
    return 0


def cmd_params(args: argparse.Namespace) -> int:
    """Print every parameter of config/*.yaml with its unit, default and range."""
    from fsmc_ros.core.config import yaml_value, parameter_specs
    from fsmc_ros.core.params import range_text
    rows = [(key, meta['unit'] or '-', yaml_value(meta['default']), range_text(meta),
             meta['desc']) for key, meta in parameter_specs().items()]
    if args.markdown:
        print('| parameter | unit | default | range | meaning |')
        print('|---|---|---|---|---|')
        for row in rows:
            print('| ' + ' | '.join(f'`{row[0]}`' if i == 0 else row[i].replace('|', '\\|')
                                    for i in range(5)) + ' |')
    else:
        for key, unit, default, rng, desc in rows:
            print(f'{key:<36} {default:>10} {unit:<10} {rng:<22} {desc}')
    return 0


def add_scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument('--trajectory', choices=PATHS, help='reference trajectory (default circle)')
    p.add_argument('--reference', choices=('paper', 'consistent'),
                   help='reference form (default paper)')
    p.add_argument('--config', help='YAML parameter file (default config/paper.yaml)')
    p.add_argument('--duration', type=float, help='simulated duration [s]')
    p.add_argument('--dt', type=float, help='control step [s]')
    p.add_argument('--threshold', type=float, help='convergence threshold [m] (default 0.05)')
    add_param_arg(p)
    p.add_argument('--json', action='store_true', help='print one JSON object')


def add_parsers(sub: Any) -> None:
    """Add ``sim``, ``params`` and ``table1``."""
    p = sub.add_parser('sim', help='run one offline closed-loop simulation')
    add_scenario_args(p)
    p.add_argument('--controller', choices=LAWS, help='kinematic law (default paper)')
    p.add_argument('--out', help='also write the run as a rosbag2 MCAP bag directory')
    p.add_argument('--excite', type=int, metavar='SEED',
                   help='instead of the closed loop: the base open loop on the seeded '
                   'identification sequence (needs --out; for fsmc identify)')
    p.add_argument('--replay', metavar='BAG',
                   help="instead of the closed loop: the bag's /cmd_vel open loop through the "
                   "config's base, and the fit to its /odom (e.g. --config identified.yaml)")
    p.add_argument('--constant', nargs=2, type=float, metavar=('V', 'W'),
                   help='instead of the closed loop: the base open loop on a constant '
                   'command (v [m/s], omega [rad/s]) for the duration; prints its response '
                   '(mean, swing) over the second half (--out BAG also writes the log)')
    p.add_argument('--path', help='follow the route of a waypoint file (CSV x,y[,yaw][,v] '
                   'or YAML frame_id, waypoints) and stop at its goal')
    p.set_defaults(func=cmd_sim)
    p = sub.add_parser('params', help='list every parameter with unit, default and range')
    p.add_argument('--markdown', action='store_true', help='print a Markdown table')
    p.set_defaults(func=cmd_params)
    p = sub.add_parser('table1', help="reproduce the paper's Table 1")
    p.add_argument('--reference', choices=('paper', 'consistent', 'both'), default='both')
    p.add_argument('--config', help='YAML parameter file (default config/paper.yaml)')
    p.add_argument('--dt', type=float, help='control step [s]')
    add_param_arg(p, note=' (not the scenario: each row is one of the paper\'s)',
                  example='kinematic.k:=20')
    p.add_argument('--json', action='store_true')
    p.set_defaults(func=cmd_table1)
