"""``fsmc bench``: run the benchmarks of :mod:`fsmc_ros.bench` and print their figures."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from fsmc_ros import bench
from fsmc_ros.commands.report import UsageError


def cmd_bench(args: argparse.Namespace) -> int:
    """Run the benchmarks and print their figures."""
    names = [args.only] if args.only else list(bench.BENCHMARKS)
    for name in names:
        if name not in bench.BENCHMARKS:
            raise UsageError(f'unknown benchmark {name!r}; known: {", ".join(bench.BENCHMARKS)}')
    out: dict[str, Any] = {}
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


def add_parser(sub: Any) -> None:
    """Add ``bench``."""
    p = sub.add_parser('bench', help='run the benchmarks')
    p.add_argument('--json', action='store_true')
    p.add_argument('--only', help='run one benchmark by name')
    p.set_defaults(func=cmd_bench)
