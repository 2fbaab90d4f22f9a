"""What every command prints: values, metric tables and the report of one run."""

from __future__ import annotations

import argparse
import json
from typing import Any

from fsmc_ros.core.config import apply_overrides, load_config, parse_overrides
from fsmc_ros.core.metrics import DEFINITIONS, PATH_DEFINITIONS
from fsmc_ros.core.params import Config


# What report_run adds to a run's metrics about the run itself (fsmc analyze has no such
# labels: a bag's metrics are the metrics alone).
RUN_LABELS = ('trajectory', 'reference', 'controller', 'dt', 'duration', 'plant_model',
              'time_scale')


class UsageError(Exception):
    """A user error: printed as one line, exit code 2."""


def fmt(x: Any, digits: int = 4) -> str:
    """Format a metric for a table: ``never`` for None, fixed digits (``g`` past 1e4)."""
    if x is None:
        return 'never'
    if isinstance(x, bool):
        return 'yes' if x else 'NO'
    if isinstance(x, float):
        return f'{x:.{digits}g}' if abs(x) >= 1e4 else f'{x:.{digits}f}'
    return str(x)


def print_metrics(metrics: dict[str, Any], title: str) -> None:
    """Print the metrics of one run as a two-column table with their definitions."""
    print(title)
    definitions = {**DEFINITIONS, **PATH_DEFINITIONS}
    width = max(len(k) for k in definitions)
    for key in definitions:
        if key in metrics:
            # None is "never" for a time (convergence, goal), "n/a" for a value not measured
            value = metrics[key]
            text = fmt(value) if value is not None or key.endswith('_s') else 'n/a'
            print(f'  {key:<{width}}  {text:>10}')
    print(f"  (threshold {metrics['threshold_m']} m; disturbance from "
          f"{fmt(metrics['disturbance_start_s'], 2)} s; {metrics['samples']} samples)")


def report_run(command: str, config: Any, metrics: dict[str, Any], as_json: bool,
               bag: Any | None = None, suffix: str = '', **extra: Any) -> None:
    """
    Print the metrics of one run of ``fsmc sim`` or ``fsmc bringup``, as a table or JSON.

    The scenario (trajectory, reference, law, dt, duration, plant model, time scale) is added
    to the metrics from ``config``; ``extra`` adds or overrides keys; ``suffix`` ends the
    table's title.
    """
    from fsmc_ros.core.trajectory import config_time_scale
    sc = config.scenario
    metrics = dict(metrics)
    metrics.update(trajectory=sc.trajectory, reference=sc.reference,
                   controller=config.kinematic.law, dt=sc.dt, duration=sc.duration,
                   plant_model=config.plant.model)
    metrics.update(extra)
    if 'time_scale' not in metrics:
        metrics['time_scale'] = config_time_scale(config).scale
    if bag:
        metrics['bag'] = str(bag)
    if as_json:
        print(json.dumps(metrics, sort_keys=True))
        return
    mode = f' ({metrics["mode"]})' if 'mode' in metrics else ''
    print_metrics(metrics, f'{command}{mode}: {metrics["trajectory"]} '
                           f'({metrics["reference"]} reference), {metrics["controller"]} law, '
                           f'{sc.duration:g} s at dt = {sc.dt:g} s{suffix}')


def add_param_arg(p: argparse.ArgumentParser, over: str = 'the config (after --config)',
                  note: str = '', example: str = 'base.omega_gain:=0.6') -> None:
    """
    Add ``-p NAME:=VALUE`` (repeatable): a parameter over the config, the ROS 2 way.

    Every command that reads a configuration takes it from here; ``over`` says which
    configuration it sets (``--help``), ``note`` what the command does with it.
    """
    p.add_argument('-p', '--param', dest='params', action='append', default=[],
                   metavar='NAME:=VALUE', help=f'set one parameter over {over}, e.g. '
                   f'-p {example} (repeatable, applied last; checked like a YAML value, '
                   f'fsmc params lists the names){note}')


def overrides_of(args: argparse.Namespace) -> dict[str, Any]:
    """Return the ``-p`` overrides of the command line as dotted values (names checked)."""
    return parse_overrides(getattr(args, 'params', None))


def params_text(args: argparse.Namespace) -> str:
    """Return the ``-p`` items as given (``-p kinematic.k:=30 ...``), or ``''`` if none."""
    return ' '.join(f'-p {item}' for item in getattr(args, 'params', None) or ())


def with_params(config: Config, args: argparse.Namespace) -> Config:
    """Return ``config`` with the ``-p`` overrides of ``args`` applied and validated."""
    return apply_overrides(config, overrides_of(args), '-p')


def scenario_options(args: argparse.Namespace) -> dict[str, Any]:
    """Return the dotted values of the scenario options given (``--trajectory`` ... ``--dt``)."""
    options: dict[str, Any] = {}
    for name in ('trajectory', 'reference', 'duration', 'dt', 'threshold'):
        value = getattr(args, name, None)
        if value is not None:
            options[f'scenario.{name}'] = value
    controller = getattr(args, 'controller', None)
    if controller is not None:
        options['kinematic.law'] = controller
    return options


def config_of(args: argparse.Namespace, options: dict[str, Any] | None = None,
              fixed: dict[str, str] | None = None) -> Config:
    """
    Return the config of a command: ``--config`` (default paper.yaml), its options, then -p.

    ``options`` are the dotted values of the command's own options (``--dt`` ...), checked
    after the file; ``fixed`` maps the parameters the command sets itself (``table1``: each
    row's trajectory) to the reason a ``-p`` of them is refused. An error is one line naming
    the file, the option or ``-p``.
    """
    params = overrides_of(args)
    for key, why in (fixed or {}).items():
        if key in params:
            raise UsageError(f'-p {key}: {why}')
    config = apply_overrides(load_config(getattr(args, 'config', None)), options, 'options')
    return apply_overrides(config, params, '-p')
