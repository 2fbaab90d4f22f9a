"""
The ``fsmc`` command: the argument parser and ``main`` (the commands are in ``commands/``).

Every error a user can cause (unknown trajectory, bad YAML, out-of-range value, bad bag)
ends in one line on stderr, ``fsmc: error: ...``, and exit code 2. Any other exception is a
bug: its traceback is printed with a line asking to report it.
"""

from __future__ import annotations

import argparse
import sys
import traceback

from fsmc_ros.bag import BagError
from fsmc_ros.commands import analyze, bag, bench, bringup, calibrate, identify, report, sim
from fsmc_ros.commands import study, tune
from fsmc_ros.core.config import ConfigError
from fsmc_ros.graph import GraphError

EXIT_USAGE = 2
EXIT_BUG = 3
ISSUES_URL = 'the fsmc_ros issue tracker'
# The package's own error types: a user can cause them, and they are one line.
USER_ERRORS = (report.UsageError, ConfigError, BagError)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, not usage + traceback
        raise report.UsageError(f'{self.prog}: {message}')


def build_parser() -> argparse.ArgumentParser:
    """Build the argument parser of ``fsmc`` with every sub-command."""
    parser = _Parser(prog='fsmc', description=__doc__.splitlines()[1])
    sub = parser.add_subparsers(dest='command', parser_class=_Parser)
    sub.required = True
    sim.add_parsers(sub)
    bench.add_parser(sub)
    bag.add_bag_parser(sub)
    bag.add_replay_parser(sub)
    analyze.add_parser(sub)
    bringup.add_parser(sub)
    study.add_parsers(sub)
    tune.add_parser(sub)
    identify.add_parser(sub)
    calibrate.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``fsmc`` console script."""
    try:
        args = build_parser().parse_args(argv)
        return int(args.func(args) or 0)
    except USER_ERRORS as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f'fsmc: error: {msg}', file=sys.stderr)
        return EXIT_USAGE
    except GraphError as exc:
        print(f'fsmc: error: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0
    except Exception:  # noqa: B902 - a bug: show it whole, and say where to report it
        traceback.print_exc()
        print(f'fsmc: internal error (a bug): please report it, with the traceback above, '
              f'to {ISSUES_URL}', file=sys.stderr)
        return EXIT_BUG


if __name__ == '__main__':
    sys.exit(main())
