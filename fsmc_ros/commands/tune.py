"""``fsmc tune``: gains for a base over the study's distribution (doc/tuning.md)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from fsmc_ros.commands.report import add_param_arg, config_of, fmt, UsageError
from fsmc_ros.core.params import LAWS

# The validation figures printed before / after, from the cost's terms.
ROWS = (('cost', 'cost J'), ('failure_rate', 'failure rate F'),
        ('error', 'error E (normalised mean |x_e|+|y_e|, |theta_e|)'),
        ('chattering', 'chattering C (TV of v_c, omega_c per s / accel)'),
        ('effort', 'effort U (mean squared command / limits)'))


def cmd_tune(args: argparse.Namespace) -> int:
    """Tune the gains of a base; print before / after on the validation seed; write --out."""
    from fsmc_ros.studies.cluster import check_scheduler
    from fsmc_ros.studies.tune import render_params, SEARCHES, tune
    if args.search not in SEARCHES:
        raise UsageError(f'--search {args.search!r}: expected one of {", ".join(SEARCHES)}')
    if args.budget < 5:
        raise UsageError(f'--budget = {args.budget}: need at least 5 evaluations')
    if args.runs < 1 or args.validation_runs < 1:
        raise UsageError('--runs and --validation-runs must be at least 1')
    if args.seed < 0:
        raise UsageError(f'--seed = {args.seed}: expected an integer >= 0')
    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f'--jobs = {args.jobs}: need at least 1')
    check_scheduler(args.scheduler)
    if args.out and Path(args.out).is_dir():
        raise UsageError(f'--out {args.out}: is a directory, expected a file name')
    config = config_of(args)
    if config.plant.model == 'mujoco':
        # a search is 10^4-10^5 runs: on the package's compiled models, not on an engine
        raise UsageError('fsmc tune searches on the package\'s models, not on MuJoCo: fit '
                         'one to the robot (fsmc sim --config CONFIG --excite 1 --out rec; '
                         'fsmc identify rec --out base.yaml) and tune that, or run fsmc '
                         'calibrate against the physics plant (doc/physics.md)')
    result = tune(config, laws=args.laws, budget=args.budget, seed=args.seed, runs=args.runs,
                  validation_runs=args.validation_runs, scheduler=args.scheduler,
                  jobs=args.jobs, progress=not args.no_progress, search=args.search)
    summary: dict = result.summary()
    if args.out:
        try:
            Path(args.out).write_text(render_params(result, args.config), encoding='utf-8')
        except OSError as exc:
            raise UsageError(f'--out {args.out}: cannot write: {exc.strerror}') from None
        summary['out'] = str(args.out)
    if args.json:
        print(json.dumps(summary, sort_keys=True))
        return 0
    s = summary['settings']
    print(f"fsmc tune: {args.config}, {s['plant_model']} plant at dt = {s['dt_s']:g} s, "
          f"{s['trajectory']} ({s['reference']} reference), {s['duration_s']:g} s runs; "
          f"{s['search']} search, at most {s['budget']} evaluations x {s['runs']} runs per "
          f"law, seed {s['seed']}, {result.wall_s:.1f} s wall")
    for law, t in result.laws.items():
        mark = '  (chosen)' if law == result.best else ''
        print(f'  {law}{mark}: {t.evaluations:.4g} evaluations in {t.generations} '
              f'generations; training cost '
              f"{fmt(t.training_before.get('cost'))} -> {fmt(t.training_after['cost'])}")
        for name, g in t.gains.items():
            lo, hi = t.bounds[name]
            print(f'    kinematic.{name:<15} {t.gains_before[name]:>10.4g} -> {g:<10.4g}'
                  f' (searched {lo:.3g} .. {hi:.3g})')
    b, before = result.laws[result.best], result.validation_before
    print(f"Validation: {s['validation_runs']} runs of seed {s['validation_seed']} (not seen "
          f"by the search); before: the config as given ({s['law_before']} law), after: "
          f'{result.best} law, tuned:')
    print(f"  {'':<52}{'before':>10}{'after':>10}")
    print(f"  {'success rate':<52}{fmt(summary['success_rate_before']):>10}"
          f"{fmt(summary['success_rate_after']):>10}")
    for key, label in ROWS:
        print(f'  {label:<52}{fmt(before[key]):>10}'
              f'{fmt(b.validation_after[key]):>10}')
    print(f"  {summary['cost']['formula']} (doc/tuning.md)")
    if args.out:
        print(f'  wrote {args.out}')
    return 0


def add_parser(subparsers: Any) -> None:
    """Add ``tune`` to the ``fsmc`` sub-command parsers."""
    from fsmc_ros.studies.tune import (DEFAULT_BUDGET, DEFAULT_RUNS, DEFAULT_SEARCH,
                                       DEFAULT_VALIDATION_RUNS, SEARCHES)
    p = subparsers.add_parser('tune', help='tune the gains of a base over the study\'s '
                                           'distribution (differential evolution)')
    p.add_argument('--config', required=True, help='parameter file of the base (YAML)')
    add_param_arg(p)
    p.add_argument('--laws', nargs='+', choices=LAWS,
                   help="laws to tune (default: the config's); the best on validation is "
                        'written')
    p.add_argument('--search', default=DEFAULT_SEARCH, metavar='{' + ','.join(SEARCHES) + '}',
                   help=f'fast: racing and a stop on convergence; thorough: the whole '
                        f'budget, every set on every run (default {DEFAULT_SEARCH}; '
                        f'doc/tuning.md)')
    p.add_argument('--budget', type=int, default=DEFAULT_BUDGET,
                   help=f'at most this many cost evaluations per law (default '
                        f'{DEFAULT_BUDGET})')
    p.add_argument('--runs', type=int, default=DEFAULT_RUNS,
                   help=f'runs per evaluation (default {DEFAULT_RUNS})')
    p.add_argument('--validation-runs', type=int, default=DEFAULT_VALIDATION_RUNS,
                   help=f'runs of the validation (default {DEFAULT_VALIDATION_RUNS})')
    p.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    p.add_argument('--out', help='write the tuned ROS 2 parameter file here')
    p.add_argument('--jobs', type=int, help='local worker processes (default: the CPU count)')
    p.add_argument('--scheduler', metavar='tcp://HOST:PORT',
                   help='run on this Dask cluster instead of this machine')
    p.add_argument('--no-progress', action='store_true', help='no progress bar on stderr')
    p.add_argument('--json', action='store_true', help='print the summary as JSON')
    p.set_defaults(func=cmd_tune)
