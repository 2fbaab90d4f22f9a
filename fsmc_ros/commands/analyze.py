"""``fsmc analyze``: Table 1 metrics of recorded runs, side by side, and their figures."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any, Dict

from fsmc_ros.analysis.plots import plot_runs
from fsmc_ros.analysis.run import load_run
from fsmc_ros.bag import BagError
from fsmc_ros.commands.report import print_metrics


def cmd_analyze(args: argparse.Namespace) -> int:
    """Analyse one or several bags."""
    from fsmc_ros.core.config import load_config
    from fsmc_ros.core.metrics import DEFINITIONS
    from fsmc_ros.core.simulation import disturbance_window
    config = load_config(args.config)
    threshold = args.threshold if args.threshold is not None else config.scenario.threshold
    window = disturbance_window(config)   # a velocity base feels only dv, d_omega
    runs, results = [], {}
    try:
        for i, bag in enumerate(args.bags):
            if len(args.bags) > 1 and not args.json:
                print(f'[{i + 1}/{len(args.bags)}] reading {bag}', file=sys.stderr)
            run = load_run(bag, tolerant=args.tolerant)
            runs.append(run)
            results[str(bag)] = run.metrics(window, threshold, config.path)
    except BagError as exc:
        print(f'fsmc: error: {exc}', file=sys.stderr)
        return 2
    if args.plots:
        written = plot_runs(runs, args.plots)
        if not args.json:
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
    p.add_argument('--config', help='parameter file of the run (disturbance window)')
    p.add_argument('--tolerant', action='store_true',
                   help='read unfinished bags (recover complete chunks)')
    p.set_defaults(func=cmd_analyze)
