"""``fsmc analyze``: Table 1 metrics of recorded runs, side by side, and their figures."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any, Dict, Tuple

from fsmc_ros.analysis.plots import plot_runs_report
from fsmc_ros.analysis.run import load_run
from fsmc_ros.bag import BagError
from fsmc_ros.commands.report import print_metrics


def _config_for(run: Any, explicit: Any, overrides: Dict[str, Any]) -> Tuple[Any, str]:
    """Return the Config a run is analysed with, and where it came from (one line)."""
    from fsmc_ros.bag.runconfig import RECORD
    from fsmc_ros.core.config import config_from_flat, flatten, load_config
    if run.config is not None:
        base, source = run.config, f'the bag\'s {RECORD} metadata record'
    else:
        base, source = load_config(None), 'the defaults (the bag records no run configuration)'
    if explicit is None:
        return base, source
    flat = flatten(base)
    flat.update(overrides)
    return config_from_flat(flat), f'{source}, overridden by {explicit}'


def _file_values(path: str) -> Dict[str, Any]:
    """Return the parameters a --config file sets (after checking the whole file loads)."""
    from fsmc_ros.core.config import find_config, load_config, values_from_yaml_text
    load_config(path)  # every check, with its one-line ConfigError
    file = find_config(path)
    return values_from_yaml_text(file.read_text(encoding='utf-8'), str(file))


def cmd_analyze(args: argparse.Namespace) -> int:
    """Analyse one or several bags."""
    from fsmc_ros.analysis.run import parse_remap
    from fsmc_ros.core.metrics import DEFINITIONS
    from fsmc_ros.core.simulation import disturbance_window
    overrides = _file_values(args.config) if args.config else {}
    runs, results, sources = [], {}, {}
    try:
        remap = parse_remap(getattr(args, 'remap', None))
        for i, bag in enumerate(args.bags):
            if len(args.bags) > 1 and not args.json:
                print(f'[{i + 1}/{len(args.bags)}] reading {bag}', file=sys.stderr)
            run = load_run(bag, tolerant=args.tolerant, remap=remap)
            config, sources[str(bag)] = _config_for(run, args.config, overrides)
            threshold = args.threshold if args.threshold is not None \
                else config.scenario.threshold
            runs.append(run)
            # a velocity base feels only dv, d_omega: its model's disturbance window
            results[str(bag)] = run.metrics(disturbance_window(config), threshold, config.path)
    except BagError as exc:
        print(f'fsmc: error: {exc}', file=sys.stderr)
        return 2
    for bag, source in sources.items():
        # with --json on stderr, so that stdout keeps the keys of `fsmc sim --json`
        print(f'config of {bag}: {source}', file=sys.stderr if args.json else sys.stdout)
    if args.plots:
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
            v: Dict[str, Any] = results[n]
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
    p.add_argument('--remap', action='append', metavar='FROM:=TO',
                   help='read the topic FROM (/odom, /reference, /cmd_vel, /wheel_torques, '
                   '...) from the bag topic TO; repeatable')
    p.add_argument('--tolerant', action='store_true',
                   help='read unfinished bags (recover complete chunks)')
    p.set_defaults(func=cmd_analyze)
