"""The options of playing a bag back, shared by ``fsmc replay`` and the ``replay`` node."""

import argparse


def _rate(text: str) -> float:
    value = float(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError('rate must be > 0')
    return value


def add_replay_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``replay BAG [--rate R] [--topics ...] [--clock] [--loop]``."""
    parser.add_argument('bag', help='bag directory or .mcap file')
    parser.add_argument('--rate', type=_rate, default=1.0, help='time scale (default 1)')
    parser.add_argument('--topics', nargs='+', default=None, help='only these topics')
    parser.add_argument('--clock', action='store_true', help='publish /clock')
    parser.add_argument('--loop', action='store_true', help='start again at the end')
