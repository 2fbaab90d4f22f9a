"""
The ``fsmc compare`` and ``fsmc study`` sub-commands (wired into :mod:`fsmc_ros.cli`).

Handlers return an exit code; a user error raises ``ValueError`` with a one-line message.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from fsmc_ros.commands.report import add_param_arg, config_of, fmt, UsageError
from fsmc_ros.core.params import LAWS
from fsmc_ros.core.trajectory import PATHS


def _note_time_scale(config: Any, settings: dict[str, Any]) -> None:
    """Say once on stderr when the study's reference is re-timed to the limits."""
    import sys
    from fsmc_ros.core.config import load_config
    from fsmc_ros.core.simulation import time_scale_note
    from fsmc_ros.core.trajectory import config_time_scale, trajectory_from_scenario
    cfg = (config if config is not None else load_config()).with_values(
        scenario__trajectory=settings['trajectory'], scenario__reference=settings['reference'],
        scenario__duration=settings['duration_s'], scenario__dt=settings['dt_s'])
    traj = trajectory_from_scenario(cfg.scenario)
    note = time_scale_note(config_time_scale(cfg, traj), traj)
    if note:
        print(f'fsmc: note: {note}', file=sys.stderr)


# What compare sets in each run itself: -p of them is refused, with the option to use.
COMPARE_FIXED = {'kinematic.law': 'compare runs every law: --laws picks them',
                 'scenario.trajectory': 'compare sets it: --trajectory (or --path)',
                 'scenario.reference': 'compare sets it: --reference'}


def cmd_compare(args: argparse.Namespace) -> int:
    """Simulate one scenario with every law; print a side-by-side table, write figures."""
    from fsmc_ros.studies.study import COMPARE_KEYS, compare_laws, compare_report, plot_compare
    laws = args.laws or list(LAWS)
    config = config_of(args, fixed=COMPARE_FIXED)
    if getattr(args, 'path', None):
        return _compare_path(args, config, laws)
    results = compare_laws(args.trajectory, config, args.reference, laws)
    report = compare_report(args.trajectory, results)
    if args.plots:
        report['plots'] = [str(p) for p in plot_compare(results, Path(args.plots))]
    if args.json:
        print(json.dumps(report, sort_keys=True))
        return 0
    from fsmc_ros.core.metrics import DEFINITIONS
    print(f"fsmc compare: {args.trajectory} ({report['reference']} reference), "
          f"{len(laws)} laws, paper disturbances and gains")
    width = max(len(k) for k in COMPARE_KEYS)
    print(f"  {'':<{width}}" + ''.join(f'{law:>12}' for law in laws))
    for key in COMPARE_KEYS:
        cells = ''.join(f"{fmt(report['laws'][law].get(key)):>12}" for law in laws)
        print(f'  {key:<{width}}' + cells)
    t1, bound = report['table1'], report['third_of_table1']
    print(f"  Table 1 ({t1['of']}): mean |x_e| {t1['mean_abs_xe']}, mean |y_e| "
          f"{t1['mean_abs_ye']}; a third: {bound['mean_abs_xe']:.4f}, "
          f"{bound['mean_abs_ye']:.4f}")
    for key, value in report['checks'].items():
        print(f'  {key}: {fmt(value)}')
    print('Definitions:')
    for key in COMPARE_KEYS:
        print(f'  {key}: {DEFINITIONS[key]}')
    for p in report.get('plots', []):
        print(f'  wrote {p}')
    return 0


def cmd_study(args: argparse.Namespace) -> int:
    """Run the Monte-Carlo study; print success rates; write CSV, JSON and PNGs with --out."""
    from fsmc_ros.studies.cluster import check_scheduler
    from fsmc_ros.studies.study import LAWS, SUCCESS_DEFINITION, run_study, write_study
    if args.runs < 1:
        raise UsageError(f'--runs = {args.runs}: need at least 1 run')
    if args.seed < 0:
        raise UsageError(f'--seed = {args.seed}: expected an integer >= 0')
    if (args.duration is not None and args.duration <= 0.0) or (args.dt is not None
                                                                and args.dt <= 0.0):
        raise UsageError('--duration and --dt must be > 0')
    config = config_of(args) if args.config or args.params else None
    if args.base_errors == 'classes' and (config is None or config.plant.model != 'velocity'):
        raise UsageError('--base-errors classes: needs a velocity base (a --config with '
                         'plant.model: velocity)')
    if args.base_errors == 'physics' and (config is None or config.plant.model != 'mujoco'):
        raise UsageError('--base-errors physics: needs a MuJoCo plant (a --config with '
                         'plant.model: mujoco, e.g. config/mujoco_skid_steer.yaml)')
    max_slope = getattr(args, 'max_slope', None)
    if max_slope is not None and args.base_errors != 'physics':
        raise UsageError('--max-slope: only with --base-errors physics')
    if max_slope is not None and not 0.0 <= max_slope <= 0.5:
        raise UsageError(f'--max-slope {max_slope:g}: expected 0 to 0.5 rad')
    if getattr(args, 'path', None):
        return _study_path(args, config)
    common = dict(runs=args.runs, seed=args.seed, duration=args.duration, dt=args.dt,
                  laws=args.laws or LAWS, config=config, trajectory=args.trajectory,
                  reference=args.reference, jobs=args.jobs, progress=not args.no_progress,
                  scheduler=check_scheduler(args.scheduler))
    if config is not None and config.plant.model == 'mujoco':
        from fsmc_ros.studies.physics_study import run_physics_study
        result = run_physics_study(**common, physics_errors=args.base_errors == 'physics',
                                   physics_ranges=_physics_ranges(args))
    else:
        result = run_study(**common, base_errors=args.base_errors == 'classes')
    _note_time_scale(config, result.settings)
    summary: dict[str, Any] = result.summary()
    if args.out:
        summary['files'] = [str(p) for p in write_study(result, Path(args.out))]
    if args.json:
        print(json.dumps(summary, sort_keys=True))
        return 0
    s = summary['settings']
    print(f"fsmc study: {s['runs']} runs of {s['duration_s']:g} s at dt = {s['dt_s']:g} s, "
          f"{s['trajectory']} ({s['reference']} reference), seed {s['seed']}, "
          f"{result.wall_s:.1f} s wall")
    velocity = s.get('plant_model') == 'velocity' or s.get('actuation') == 'velocity'
    tv_key = 'tv_rate_omega_c' if velocity else 'tv_rate_tau'  # no torques on a velocity base
    head = ('success', 'mean|x_e| p50', 'p95', 'mean|y_e| p50', 'p95',
            'TV(w_c)/s p50' if velocity else 'TV(tau)/s p50', 'steady p50', 'p95', 'max')
    print(f"  {'law':<10}" + ''.join(f'{h:>14}' for h in head))
    for law, row in summary['laws'].items():
        m = row['metrics']
        cells = [f"{100 * row['success_rate']:.1f} %"]
        for key, q in (('mean_abs_xe', 'median'), ('mean_abs_xe', 'p95'),
                       ('mean_abs_ye', 'median'), ('mean_abs_ye', 'p95'),
                       (tv_key, 'median'), ('steady_position_error', 'median'),
                       ('steady_position_error', 'p95'), ('steady_position_error', 'max')):
            cells.append(fmt(m[key].get(q)))
        print(f'  {law:<10}' + ''.join(f'{c:>14}' for c in cells))
    print(f'Success: {SUCCESS_DEFINITION} (recovery '
          f"{s['ranges']['recovery']:g} s, threshold {s['threshold_m']:g} m).")
    for p in summary.get('files', []):
        print(f'  wrote {p}')
    return 0


def _compare_path(args: argparse.Namespace, config: Any, laws: Any) -> int:
    """``fsmc compare --path FILE``: every law follows the route; path metrics side by side."""
    from fsmc_ros.studies.path_study import (compare_path_laws, PATH_COMPARE_KEYS,
                                             path_compare_report)
    from fsmc_ros.studies.study import plot_compare
    results = compare_path_laws(args.path, config, laws)
    report = path_compare_report(args.path, results)
    if args.plots:
        report['plots'] = [str(p) for p in plot_compare(
            {law: run.result for law, run in results.items()}, Path(args.plots))]
    if args.json:
        print(json.dumps(report, sort_keys=True))
        return 0
    print(f"fsmc compare: path {args.path} ({report['path_length_m']:.2f} m, "
          f"{report['path_duration_s']:.2f} s reference), {len(laws)} laws")
    width = max(len(k) for k in PATH_COMPARE_KEYS)
    print(f"  {'':<{width}}" + ''.join(f'{law:>12}' for law in laws))
    for key in PATH_COMPARE_KEYS:
        cells = ''.join(f"{fmt(report['laws'][law].get(key)):>12}" for law in laws)
        print(f'  {key:<{width}}' + cells)
    print('Definitions:')
    for key, text in report['definitions'].items():
        print(f'  {key}: {text}')
    for p in report.get('plots', []):
        print(f'  wrote {p}')
    return 0


def _physics_ranges(args: argparse.Namespace) -> Any:
    """Return what ``--base-errors physics`` draws: the defaults, the slope to --max-slope."""
    if getattr(args, 'max_slope', None) is None:
        return None
    from fsmc_ros.studies.physics_study import PhysicsRanges
    return PhysicsRanges(slope=(0.0, float(args.max_slope)))


def _study_path(args: argparse.Namespace, config: Any) -> int:
    """``fsmc study --path FILE``: arrival from drawn initial errors, per law."""
    from fsmc_ros.studies.cluster import check_scheduler
    from fsmc_ros.studies.path_study import run_path_study
    from fsmc_ros.studies.study import LAWS as STUDY_LAWS
    result = run_path_study(args.path, runs=args.runs, seed=args.seed,
                            laws=args.laws or STUDY_LAWS, config=config, jobs=args.jobs,
                            scheduler=check_scheduler(args.scheduler),
                            base_errors=args.base_errors == 'classes',
                            physics_errors=args.base_errors == 'physics',
                            physics_ranges=_physics_ranges(args))
    summary: dict[str, Any] = result.summary()
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / 'summary.json').write_text(json.dumps(summary, sort_keys=True, indent=1))
        summary['files'] = [str(out / 'summary.json')]
    if args.json:
        print(json.dumps(summary, sort_keys=True))
        return 0
    s = summary['settings']
    print(f"fsmc study: {s['runs']} runs per law on path {s['path']}, seed {s['seed']}, "
          f'{result.wall_s:.1f} s wall')
    head = ('success', 'goal s p50', 'p95', 'final err p95', 'max xte p95')
    print(f"  {'law':<10}" + ''.join(f'{h:>15}' for h in head))
    for law, row in summary['laws'].items():
        m = row['metrics']
        cells = [f"{100 * row['success_rate']:.1f} %",
                 fmt(m['goal_reached_s'].get('median')), fmt(m['goal_reached_s'].get('p95')),
                 fmt(m['final_position_error'].get('p95')),
                 fmt(m['max_cross_track_error'].get('p95'))]
        print(f'  {law:<10}' + ''.join(f'{c:>15}' for c in cells))
    print(f"Success: {summary['definitions']['success']}.")
    for p in summary.get('files', []):
        print(f'  wrote {p}')
    return 0


def add_parsers(subparsers: Any) -> None:
    """Add ``compare`` and ``study`` to the ``fsmc`` sub-command parsers."""
    p = subparsers.add_parser('compare', help='one scenario, every law, side by side')
    p.add_argument('--trajectory', choices=PATHS, default='circle',
                   help='reference trajectory (default circle)')
    p.add_argument('--reference', choices=('paper', 'consistent'), default='consistent',
                   help='reference form (default consistent)')
    p.add_argument('--config', help='YAML parameter file (default config/paper.yaml)')
    p.add_argument('--laws', nargs='+', choices=LAWS, help='laws (default all)')
    add_param_arg(p)
    p.add_argument('--plots', help='write overlaid figures (PNG) into this directory')
    p.add_argument('--path', help='follow the route of a waypoint file instead (path metrics)')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.set_defaults(func=cmd_compare)
    p = subparsers.add_parser('study', help='Monte-Carlo robustness study of every law')
    p.add_argument('--runs', type=int, default=500, help='number of runs (default 500)')
    p.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    p.add_argument('--duration', type=float,
                   help="run duration [s] (default 10; a velocity base: the config's)")
    p.add_argument('--dt', type=float,
                   help="control step [s] (default 0.001; a velocity base: the config's)")
    p.add_argument('--trajectory', choices=PATHS, default='sine',
                   help='reference trajectory (default sine)')
    p.add_argument('--reference', choices=('paper', 'consistent'), default='consistent')
    p.add_argument('--config', help='YAML parameter file (default config/paper.yaml)')
    p.add_argument('--laws', nargs='+', choices=LAWS, help='laws (default all)')
    add_param_arg(p)
    p.add_argument('--base-errors', choices=('none', 'classes', 'physics'), default='none',
                   help="classes (a velocity base): also draw each run's base from the "
                   'classes of a real base (turn and speed gains, centre-of-rotation offset, '
                   'turn deadband, biases; ranges in doc/real_bases.md); physics (a MuJoCo '
                   "plant): the ground's friction, a payload and a slope (doc/physics.md)")
    p.add_argument('--max-slope', type=float, metavar='RAD',
                   help='--base-errors physics: the steepest slope drawn (default 0.07 rad, '
                   '4 degrees; 0: flat ground)')
    p.add_argument('--jobs', type=int, help='worker processes (default: one per law, at most '
                                            'the CPU count)')
    p.add_argument('--scheduler', metavar='tcp://HOST:PORT',
                   help='run on this Dask cluster instead of this machine')
    p.add_argument('--out', help='write runs.csv, summary.json and PNG figures here')
    p.add_argument('--no-progress', action='store_true', help='no progress bar on stderr')
    p.add_argument('--path', help='follow the route of a waypoint file from drawn initial '
                   'errors (one run a second: use tens of --runs)')
    p.add_argument('--json', action='store_true', help='print the summary as JSON')
    p.set_defaults(func=cmd_study)
