"""``fsmc analyze``: Table 1 metrics of recorded runs, side by side, and their figures."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from fsmc_ros.bag import BagError
from fsmc_ros.commands.report import (add_param_arg, overrides_of, params_text,
                                      print_metrics, UsageError)


def _config_for(run: Any, explicit: Any,
                overrides: list[tuple[str, dict[str, Any]]]) -> tuple[Any, str]:
    """
    Return the Config a run is analysed with, and where it came from (one line).

    The bag's record (else the defaults), then each ``(source, values)`` of ``overrides``
    in turn: what the ``--config`` file sets, then the ``-p`` values; ``explicit`` names
    them (None: neither was given).
    """
    from fsmc_ros.bag.runconfig import RECORD
    from fsmc_ros.core.config import apply_overrides, load_config
    if run.config is not None:
        config, source = run.config, f'the bag\'s {RECORD} metadata record'
    else:
        config, source = load_config(None), 'the defaults (the bag records no run configuration)'
    if explicit is None:
        return config, source
    for where, values in overrides:
        config = apply_overrides(config, values, where)
    return config, f'{source}, overridden by {explicit}'


def _file_values(path: str) -> dict[str, Any]:
    """Return the parameters a --config file sets (after checking the whole file loads)."""
    from fsmc_ros.core.config import find_config, load_config, values_from_yaml_text
    load_config(path)  # every check, with its one-line ConfigError
    file = find_config(path)
    return values_from_yaml_text(file.read_text(encoding='utf-8'), str(file))


def analyze_bag(task: tuple[Any, ...]) -> tuple[dict[str, Any], str, Any]:
    """
    Metrics of one bag, where its config came from, and its run if kept: one task.

    ``task`` = (bag, tolerant, remap, what overrides the recorded config (--config, -p),
    their (source, values) in order, --threshold, keep the run); module-level, so it runs
    alike here, in a local process or on a Dask worker.
    """
    from fsmc_ros.core.simulation import disturbance_window
    bag, tolerant, remap, explicit, overrides, threshold, keep = task
    from fsmc_ros.analysis.run import load_run
    run = load_run(bag, tolerant=tolerant, remap=remap)
    config, source = _config_for(run, explicit, overrides)
    if threshold is None:
        threshold = config.scenario.threshold
    # a velocity base feels only dv, d_omega: its model's disturbance window
    metrics = run.metrics(disturbance_window(config), threshold, config.path)
    return metrics, source, (run if keep else None)


def cmd_analyze(args: argparse.Namespace) -> int:
    """Analyse one or several bags."""
    from fsmc_ros.analysis.run import parse_remap
    from fsmc_ros.core.metrics import DEFINITIONS
    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f'--jobs = {args.jobs}: need at least 1')
    overrides = [(args.config, _file_values(args.config))] if args.config else []
    overrides.append(('-p', overrides_of(args)))
    explicit = ' and '.join(x for x in (args.config, params_text(args)) if x) or None
    runs, results, sources = [], {}, {}
    quiet = len(args.bags) == 1 or args.json
    printed = [0]

    def progress(done: float, total: int) -> None:
        if not quiet and int(done) > printed[0]:
            printed[0] = int(done)
            print(f'[{printed[0]}/{total}] analysed', file=sys.stderr)

    try:
        remap = parse_remap(getattr(args, 'remap', None))
        tasks = [(str(bag), args.tolerant, remap, explicit, overrides, args.threshold,
                  bool(args.plots)) for bag in args.bags]
        from fsmc_ros.studies.cluster import check_scheduler, Executor
        with Executor(check_scheduler(args.scheduler), args.jobs or 1) as executor:
            outputs = executor.map(analyze_bag, tasks, progress)
    except BagError as exc:
        print(f'fsmc: error: {exc}', file=sys.stderr)
        return 2
    for bag, (metrics, source, run) in zip(args.bags, outputs):
        results[str(bag)] = metrics
        sources[str(bag)] = source
        if run is not None:
            runs.append(run)
    for bag, source in sources.items():
        # with --json on stderr, so that stdout keeps the keys of `fsmc sim --json`
        print(f'config of {bag}: {source}', file=sys.stderr if args.json else sys.stdout)
    if args.plots:
        from fsmc_ros.analysis.plots import plot_runs_report
        written, skipped = plot_runs_report(runs, args.plots)
        if not args.json:
            for line in skipped:
                print(line)
            print(f'wrote {len(written)} figure files to {args.plots}')
    if args.json:
        out: Any = next(iter(results.values())) if len(results) == 1 else results
        print(json.dumps(out, sort_keys=True))
        return 0
    if len(results) == 1:
        bag, metrics = next(iter(results.items()))
        print_metrics(metrics, f'fsmc analyze: {bag}')
        return 0
    names = list(results)
    width = max(len(k) for k in DEFINITIONS)
    print(f"{'metric':<{width}}  " + '  '.join(f'{n[-18:]:>18}' for n in names))
    for key in DEFINITIONS:
        cells = []
        for n in names:
            v: dict[str, Any] = results[n]
            x = v.get(key)
            cells.append(f'{"never" if x is None else f"{x:.4f}":>18}')
        print(f'{key:<{width}}  ' + '  '.join(cells))
    return 0


def add_parser(subparsers: Any) -> None:
    """Add the ``analyze`` sub-command."""
    p = subparsers.add_parser('analyze', help='metrics and figures of recorded bags')
    p.add_argument('bags', nargs='+', help='bag directories or .mcap files')
    p.add_argument('--json', action='store_true', help='print JSON (same keys as fsmc sim)')
    p.add_argument('--plots', metavar='DIR', help='write PNG and PDF figures into DIR')
    p.add_argument('--threshold', type=float, help='convergence threshold [m]')
    p.add_argument('--config', help='parameter file whose values override the run\'s '
                   'recorded configuration (disturbance window, threshold)')
    add_param_arg(p, over="the run's recorded configuration (the bag's record, else the "
                  'defaults; then --config)', note=': what the analysis takes from it '
                  '(scenario.threshold, the disturbance window, path.*); a --threshold '
                  'option still wins', example='scenario.threshold:=0.1')
    p.add_argument('--remap', action='append', metavar='FROM:=TO',
                   help='read the topic FROM (/odom, /reference, /cmd_vel, /wheel_torques, '
                   '...) from the bag topic TO; repeatable')
    p.add_argument('--tolerant', action='store_true',
                   help='read unfinished bags (recover complete chunks)')
    p.add_argument('--jobs', type=int, help='local worker processes (default 1)')
    p.add_argument('--scheduler', metavar='tcp://HOST:PORT',
                   help='read the bags on this Dask cluster (the workers must see the '
                        'same paths)')
    p.set_defaults(func=cmd_analyze)
