"""``fsmc analyze``: Table 1 metrics of recorded runs, side by side, and their figures."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any, Dict

from fsmc_ros.analysis.plots import plot_runs
from fsmc_ros.analysis.run import bag_metrics
from fsmc_ros.bag import BagError
from fsmc_ros.commands.report import print_metrics, UsageError
from fsmc_ros.studies.cluster import check_scheduler, Executor


def cmd_analyze(args: argparse.Namespace) -> int:
    """Analyse one or several bags."""
    from fsmc_ros.core.config import load_config
    from fsmc_ros.core.metrics import DEFINITIONS
    from fsmc_ros.core.simulation import disturbance_window
    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f'--jobs = {args.jobs}: need at least 1')
    config = load_config(args.config)
    threshold = args.threshold if args.threshold is not None else config.scenario.threshold
    window = disturbance_window(config)   # a velocity base feels only dv, d_omega
    runs, results = [], {}
    tasks = [(str(bag), args.tolerant, window, threshold, bool(args.plots))
             for bag in args.bags]
    quiet = len(args.bags) == 1 or args.json

    printed = [0]

    def progress(done: float, total: int) -> None:
        if not quiet and int(done) > printed[0]:
            printed[0] = int(done)
            print(f'[{printed[0]}/{total}] analysed', file=sys.stderr)

    try:
        with Executor(check_scheduler(args.scheduler), args.jobs or 1) as executor:
            outputs = executor.map(bag_metrics, tasks, progress)
    except BagError as exc:
        print(f'fsmc: error: {exc}', file=sys.stderr)
        return 2
    for bag, (metrics, run) in zip(args.bags, outputs):
        results[str(bag)] = metrics
        if run is not None:
            runs.append(run)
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
    p.add_argument('--jobs', type=int, help='local worker processes (default 1)')
    p.add_argument('--scheduler', metavar='tcp://HOST:PORT',
                   help='read the bags on this Dask cluster (the workers must see the '
                        'same paths)')
    p.set_defaults(func=cmd_analyze)
