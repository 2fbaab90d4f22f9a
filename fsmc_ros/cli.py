"""
The ``fsmc`` command: simulate, reproduce Table 1, benchmark (and more sub-commands).

Every error a user can cause (unknown trajectory, bad YAML, out-of-range value, bad bag)
ends in one line on stderr, ``fsmc: error: ...``, and exit code 2.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import sys
from typing import Any, Dict, List, Optional

from fsmc_ros.core.config import ConfigError, load_config
from fsmc_ros.core.params import Config, KinematicParams
from fsmc_ros.core.trajectory import PAPER_INITIAL_ERROR, PAPER_PATHS, PATHS  # noqa: F401

EXIT_USAGE = 2
LAWS = next(meta['choices'] for name, _, meta in KinematicParams.field_specs() if name == 'law')

# Table 1 of the paper: (before [s], after [s], mean |x_e| [m], mean |y_e| [m], |theta_e|).
PAPER_TABLE1 = {
    'circle': (2.0, 7.0, 0.1216, 0.0682, 0.0293),
    'sine': (3.0, 7.0, 0.1218, 0.0685, 0.0292),
    'specific': (2.0, 7.0, 0.1893, 0.1315, 0.0282),
}


class UsageError(Exception):
    """A user error: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, not usage + traceback
        raise UsageError(f'{self.prog}: {message}')


def _config(args: argparse.Namespace, **extra: Any) -> Config:
    overrides: Dict[str, Any] = {}
    for name in ('trajectory', 'reference', 'duration', 'dt', 'threshold'):
        value = getattr(args, name, None)
        if value is not None:
            overrides[f'scenario.{name}'] = value
    controller = getattr(args, 'controller', None)
    if controller is not None:
        overrides['kinematic.law'] = controller
    overrides.update(extra)
    return load_config(args.config, overrides)


def _fmt(x: Any, digits: int = 4) -> str:
    if x is None:
        return 'never'
    if isinstance(x, float):
        return f'{x:.{digits}f}'
    return str(x)


def print_metrics(metrics: Dict[str, Any], title: str) -> None:
    """Print the metrics of one run as a two-column table with their definitions."""
    from fsmc_ros.core.metrics import DEFINITIONS
    print(title)
    width = max(len(k) for k in DEFINITIONS)
    for key in DEFINITIONS:
        if key in metrics:
            print(f'  {key:<{width}}  {_fmt(metrics[key]):>10}')
    print(f"  (threshold {metrics['threshold_m']} m; disturbance from "
          f"{_fmt(metrics['disturbance_start_s'], 2)} s; {metrics['samples']} samples)")


def report_run(command: str, config: Any, metrics: Dict[str, Any], as_json: bool,
               bag: Optional[Any] = None, suffix: str = '', **extra: Any) -> None:
    """
    Print the metrics of one run of ``fsmc sim`` or ``fsmc bringup``, as a table or JSON.

    The scenario (trajectory, reference, law, dt, duration) is added to the metrics from
    ``config``; ``extra`` adds or overrides keys; ``suffix`` ends the table's title.
    """
    sc = config.scenario
    metrics = dict(metrics)
    metrics.update(trajectory=sc.trajectory, reference=sc.reference,
                   controller=config.kinematic.law, dt=sc.dt, duration=sc.duration)
    metrics.update(extra)
    if bag:
        metrics['bag'] = str(bag)
    if as_json:
        print(json.dumps(metrics, sort_keys=True))
        return
    mode = f' ({metrics["mode"]})' if 'mode' in metrics else ''
    print_metrics(metrics, f'{command}{mode}: {metrics["trajectory"]} '
                           f'({metrics["reference"]} reference), {metrics["controller"]} law, '
                           f'{sc.duration:g} s at dt = {sc.dt:g} s{suffix}')


def cmd_sim(args: argparse.Namespace) -> int:
    """Run one offline simulation and print its metrics."""
    from fsmc_ros.core.simulation import run_warnings, simulate
    config = _config(args)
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


def table1_rows(config_path: Optional[str], reference: str,
                dt: Optional[float] = None) -> Dict[str, Dict[str, Any]]:
    """Metrics of the paper's three scenarios in one reference form."""
    from fsmc_ros.core.simulation import simulate
    rows = {}
    for name in PAPER_PATHS:
        overrides = {'scenario.trajectory': name, 'scenario.reference': reference,
                     'scenario.initial_error': list(PAPER_INITIAL_ERROR[name])}
        if dt is not None:
            overrides['scenario.dt'] = dt
        rows[name] = simulate(load_config(config_path, overrides)).metrics()
    return rows


def cmd_table1(args: argparse.Namespace) -> int:
    """Reproduce Table 1 in both reference forms, beside the paper's."""
    forms = ['paper', 'consistent'] if args.reference == 'both' else [args.reference]
    results = {form: table1_rows(args.config, form, args.dt) for form in forms}
    if args.json:
        print(json.dumps({'paper': {k: dict(zip(
            ('convergence_time_before_s', 'convergence_time_after_s', 'mean_abs_xe',
             'mean_abs_ye', 'mean_abs_theta_e'), v)) for k, v in PAPER_TABLE1.items()},
            **results}, sort_keys=True))
        return 0
    labels = ('Convergence time before disturbances (s)',
              'Convergence time after disturbances (s)',
              'Mean position error of x_e (m)', 'Mean position error of y_e (m)',
              'Mean orientation error of theta_e (rad)')
    keys = ('convergence_time_before_s', 'convergence_time_after_s', 'mean_abs_xe',
            'mean_abs_ye', 'mean_abs_theta_e')

    def table(title: str, cells: Dict[str, List[Any]]) -> None:
        print(title)
        print(f"  {'':<42}" + ''.join(f'{n:>11}' for n in PAPER_PATHS))
        for i, label in enumerate(labels):
            digits = 1 if i < 2 else 4
            cols = ''.join(f'{_fmt(cells[n][i], digits):>11}' for n in PAPER_PATHS)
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


def cmd_bench(args: argparse.Namespace) -> int:
    """Run the benchmarks and print their figures."""
    from fsmc_ros import bench
    names = [args.only] if args.only else list(bench.BENCHMARKS)
    for name in names:
        if name not in bench.BENCHMARKS:
            raise UsageError(f'unknown benchmark {name!r}; known: {", ".join(bench.BENCHMARKS)}')
    out: Dict[str, Any] = {}
    for name in names:
        figures = bench.BENCHMARKS[name]()
        out.update(figures)
        if not args.json:
            for key, value in figures.items():
                print(f'{key:<36} {value:.6g}' if isinstance(value, float)
                      else f'{key:<36} {value}')
            sys.stdout.flush()
    if args.json:
        print(json.dumps(out, sort_keys=True))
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


def _add_scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument('--trajectory', choices=PATHS, help='reference trajectory (default circle)')
    p.add_argument('--reference', choices=('paper', 'consistent'),
                   help='reference form (default paper)')
    p.add_argument('--config', help='YAML parameter file (default config/paper.yaml)')
    p.add_argument('--duration', type=float, help='simulated duration [s]')
    p.add_argument('--dt', type=float, help='control step [s]')
    p.add_argument('--threshold', type=float, help='convergence threshold [m] (default 0.05)')
    p.add_argument('--json', action='store_true', help='print one JSON object')


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser of ``fsmc`` with every sub-command."""
    parser = _Parser(prog='fsmc', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', parser_class=_Parser)
    sub.required = True
    p = sub.add_parser('sim', help='run one offline closed-loop simulation')
    _add_scenario_args(p)
    p.add_argument('--controller', choices=LAWS, help='kinematic law (default paper)')
    p.add_argument('--out', help='also write the run as a rosbag2 MCAP bag directory')
    p.set_defaults(func=cmd_sim)
    p = sub.add_parser('params', help='list every parameter with unit, default and range')
    p.add_argument('--markdown', action='store_true', help='print a Markdown table')
    p.set_defaults(func=cmd_params)
    p = sub.add_parser('table1', help="reproduce the paper's Table 1")
    p.add_argument('--reference', choices=('paper', 'consistent', 'both'), default='both')
    p.add_argument('--config', help='YAML parameter file (default config/paper.yaml)')
    p.add_argument('--dt', type=float, help='control step [s]')
    p.add_argument('--json', action='store_true')
    p.set_defaults(func=cmd_table1)
    p = sub.add_parser('bench', help='run the benchmarks')
    p.add_argument('--json', action='store_true')
    p.add_argument('--only', help='run one benchmark by name')
    p.set_defaults(func=cmd_bench)
    for module, fn in (('fsmc_ros.bag.commands', 'add_bag_parser'),
                       ('fsmc_ros.bag.commands', 'add_replay_parser'),
                       ('fsmc_ros.analysis.commands', 'add_parsers'),
                       ('fsmc_ros.launcher', 'add_parsers'),
                       ('fsmc_ros.study_commands', 'add_parsers')):
        # Sub-commands of optional parts; a missing module is skipped, a broken one is not.
        if importlib.util.find_spec(module) is not None:
            getattr(importlib.import_module(module), fn)(sub)
    return parser


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point of the ``fsmc`` console script."""
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args) or 0)
    except (UsageError, ConfigError, ValueError) as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f'fsmc: error: {msg}', file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0


if __name__ == '__main__':
    sys.exit(main())
