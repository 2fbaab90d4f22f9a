"""``fsmc identify``: a velocity base's model from its own log (doc/identify.md)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

from fsmc_ros.commands.report import (add_param_arg, overrides_of, params_text, UsageError,
                                      with_params)

UNITS = {'delay_steps': 'steps', 'delay': 's', 'wheel_time_constant': 's', 'v_gain': '',
         'omega_gain': '', 'v_bias': 'm/s', 'omega_bias': 'rad/s', 'omega_stiction': 'rad/s',
         'icr_offset': 'm', 'v_natural_frequency': 'rad/s', 'v_damping': '',
         'omega_natural_frequency': 'rad/s', 'omega_damping': '', 'omega_breakaway': 'rad/s',
         'omega_kinetic': 'rad/s', 'omega_slip_time': 's', 'drift_x': 'm/s', 'drift_y': 'm/s',
         'v_lag_per_turn': 's/rad'}
# The metrics --validate compares (predicted on the identified base against measured).
VALIDATED = ('steady_position_error', 'convergence_time_before_s', 'max_abs_v_c',
             'max_abs_omega_c')


def _config(args: argparse.Namespace, recorded: Any) -> tuple[Any, str]:
    """Return the config the fit starts from and where it came from (then ``-p`` over it)."""
    from fsmc_ros.bag.runconfig import RECORD
    from fsmc_ros.core.config import load_config
    if args.config:
        base, source = load_config(args.config), args.config
    elif recorded is not None:
        base, source = recorded, f"the bag's {RECORD} metadata record"
    else:
        base, source = load_config(None), 'the defaults (the bag records no run configuration)'
    params = params_text(args)
    return with_params(base, args), (f'{source} with {params}' if params else source)


def _plot(result: Any, directory: str) -> list[str]:
    """Overlay measured and predicted v, omega and the XY path of each log; return files."""
    import numpy as np
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for i, (log, pred) in enumerate(zip(result.logs, result.predicted)):
        fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
        for ax, key, unit in ((axes[0], 'v', 'm/s'), (axes[1], 'omega', 'rad/s')):
            ax.plot(log.t, getattr(log, key), label='measured (/odom)', lw=1.2)
            ax.plot(log.t, pred[key], '--', label='model (replayed /cmd_vel)', lw=1.0)
            ax.axvline(log.t[(2 * len(log.t)) // 3], color='0.6', lw=0.8)
            if log.exclude is not None and log.exclude.any():
                ax.fill_between(log.t, 0, 1, where=log.exclude, color='0.85',
                                transform=ax.get_xaxis_transform(), label='left out')
            ax.set_xlabel('t [s]')
            ax.set_ylabel(f'{key} [{unit}]')
            ax.legend(loc='best', fontsize=8)
        fit = (result.fit_percent_v, result.fit_percent_omega)
        axes[0].set_title(f'v: fit {fit[0]:.1f} % on the held-out third (right of the line)')
        axes[1].set_title(f'omega: fit {fit[1]:.1f} %')
        # the model's path from the log's first pose
        x0, y0, th0 = log.x[0], log.y[0], log.theta[0]
        c, s = np.cos(th0), np.sin(th0)
        px, py = pred['x'] - pred['x'][0], pred['y'] - pred['y'][0]
        axes[2].plot(log.x, log.y, label='measured')
        axes[2].plot(x0 + c * px - s * py, y0 + s * px + c * py, '--', label='model')
        axes[2].set_aspect('equal', adjustable='datalim')
        axes[2].set_xlabel('x [m]')
        axes[2].set_ylabel('y [m]')
        axes[2].set_title('path (open loop: drift is expected)')
        axes[2].legend(loc='best', fontsize=8)
        fig.tight_layout()
        name = f'identify_{i}_{Path(log.name).stem or "log"}'
        for ext in ('png', 'pdf'):
            path = out / f'{name}.{ext}'
            fig.savefig(path)
            written.append(str(path))
        plt.close(fig)
    return written


def _print(result: Any, bags: list[str], source: str, out: str | None,
           forced: bool = False) -> None:
    """Print the structures compared, then the chosen one as a table: value, interval, unit."""
    from fsmc_ros.core.identify import structure_parameters
    print(f'fsmc identify: {", ".join(bags)} ({result.samples} samples, odometry period '
          f'{result.dt * 1e3:.4g} ms; config from {source})')
    print('  structures (held-out last third; BIC = n ln(RSS/n) + k ln n, least chosen'
          + (', --model forced' if forced else '') + '):')
    print(f'    {"structure":<30} {"k":>3} {"fit v %":>8} {"fit w %":>8} {"BIC":>11}')
    for row in result.comparison:
        mark = ('  <- chosen' if row['chosen'] else
                '' if row.get('significant', True) else '  (added parameters null at 95 %)')
        print(f"    {row['structure']:<30} {row['parameters']:>3} "
              f"{row['fit_percent_v']:>8.2f} {row['fit_percent_omega']:>8.2f} "
              f"{row['bic']:>11.1f}{mark}")
    print(f'  structure: {result.structure}')
    shown = ('delay_steps', 'delay', *structure_parameters(result.structure), 'icr_offset')
    for name in shown:
        key = f'base.{name}'
        value = result.parameters[key]
        iv = result.intervals.get(key)
        if name in result.at_bound:
            cell = f'at its bound ({value:g})'
        elif iv is not None:
            cell = f'[{iv[0]:.4g}, {iv[1]:.4g}]'
        elif name in result.not_identifiable:
            cell = 'not identifiable (kept)'
        else:
            cell = ''
        print(f'  {key:<26} {value:>10.4g} {UNITS[name]:<6} {cell}')
    print(f'  {"total command delay":<26} {result.delay_total_s:>10.4g} s      '
          f'(to dt/substeps = {result.dt / result.substeps * 1e3:.3g} ms)')
    print(f'  {"wheel_separation_multiplier":<26} {result.wheel_separation_multiplier:>10.4g}'
          '        (diff_drive_controller: turn rate = commanded)')
    print(f'  fit on the held-out last third: v {result.fit_percent_v:.1f} %, '
          f'omega {result.fit_percent_omega:.1f} %')
    if result.residual:
        rv, rw = result.residual['v'], result.residual['omega']
        print(f"  the model's own error ({rv.source}): v {rv.rms:.3g} m/s RMS to "
              f'{rv.bandwidth:.3g} Hz, omega {rw.rms:.3g} rad/s RMS to {rw.bandwidth:.3g} Hz')
    o = result.observed
    print(f"  observed: |v| <= {o['v_max']:.3g} m/s, |omega| <= {o['omega_max']:.3g} rad/s, "
          f"|dv/dt| <= {o['accel_v_max']:.3g} m/s^2, |domega/dt| <= "
          f"{o['accel_omega_max']:.3g} rad/s^2 (commands: {o['cmd_v_max']:.3g} m/s, "
          f"{o['cmd_omega_max']:.3g} rad/s)")
    if out:
        print(f'wrote {out}')


def cmd_identify(args: argparse.Namespace) -> int:
    """Identify the base of one or several bags; print, write the config, plot."""
    from fsmc_ros.analysis.run import load_velocity_log, parse_remap
    from fsmc_ros.core.config import render_yaml
    from fsmc_ros.core.identify import identify, IdentificationError
    remap = parse_remap(args.remap)
    overrides_of(args)   # a bad -p is refused before the bags are read
    logs, recorded = [], None
    for bag in args.bags:
        log, config = load_velocity_log(bag, tolerant=args.tolerant, remap=remap)
        logs.append(log)
        recorded = recorded if recorded is not None else config
    config, source = _config(args, recorded)
    try:
        result = identify(logs, config, model=args.model)
    except IdentificationError as exc:
        raise UsageError(str(exc)) from None
    validations = [validate(result, bag, args.tolerant, remap) for bag in args.validate or ()]
    for line in result.warnings:
        print(f'fsmc: warning: {line}', file=sys.stderr)
    if args.out:
        header = (f'fsmc identify {" ".join(args.bags)}: the base fitted to the log (fit '
                  f'v {result.fit_percent_v:.1f} %, omega {result.fit_percent_omega:.1f} % '
                  f'on the held-out third); the rest from {source}.')
        Path(args.out).write_text(render_yaml(result.config, header) + result.residual_yaml(),
                                  encoding='utf-8')
    written = _plot(result, args.plots) if args.plots else []
    if args.json:
        out = result.to_dict()
        if validations:
            out['validation'] = validations
        print(json.dumps(out, sort_keys=True))
        return 0
    _print(result, list(args.bags), source, args.out, args.model is not None)
    for validation in validations:
        _print_validation(validation)
    if written:
        print(f'wrote {len(written)} figure files to {args.plots}')
    return 0


def validate(result: Any, bag: str, tolerant: bool, remap: Any) -> dict[str, Any]:
    """
    Simulate a closed-loop bag's run on the identified base: predicted and measured metrics.

    The bag's recorded config gives the law, its gains, the reference and the scenario;
    its ``base.*`` and ``plant`` are replaced by the identified base (``plant.model:
    velocity``). Measured: the bag's metrics as ``fsmc analyze`` computes them.
    """
    from fsmc_ros.analysis.run import load_run
    from fsmc_ros.bag import BagError
    from fsmc_ros.bag.runconfig import RECORD
    from fsmc_ros.core.simulation import disturbance_window, simulate
    try:
        run = load_run(bag, tolerant=tolerant, remap=remap)
    except BagError as exc:
        raise UsageError(f'--validate: {exc}') from None
    if run.config is None:
        raise UsageError(f'--validate {bag}: the bag records no run configuration (the '
                         f'{RECORD} metadata record of a run of the package, e.g. fsmc sim '
                         '--out or the recorder in the graph): nothing to simulate')
    recorded = run.config
    measured = run.metrics(disturbance_window(recorded), recorded.scenario.threshold,
                           recorded.path)
    identified = result.config
    config = recorded.replace(base=identified.base, plant=dataclasses.replace(
        recorded.plant, model='velocity', substeps=identified.plant.substeps))
    predicted = simulate(config).metrics()
    rows = {}
    for key in VALIDATED:
        p, m = predicted.get(key), measured.get(key)
        ratio = (p / m if p is not None and m is not None and m != 0.0 else None)
        rows[key] = {'predicted': p, 'measured': m, 'ratio': ratio}
    return {'bag': bag, 'law': recorded.kinematic.law,
            'trajectory': recorded.scenario.trajectory,
            'duration_s': recorded.scenario.duration, 'metrics': rows}


def _print_validation(validation: dict[str, Any]) -> None:
    """Print predicted against measured metrics, one table."""
    print(f"validation on {validation['bag']} (law {validation['law']}, "
          f"{validation['trajectory']}, {validation['duration_s']:g} s): the run simulated "
          'on the identified base')
    print(f'  {"metric":<28} {"predicted":>11} {"measured":>11} {"ratio":>7}')

    def cell(x: Any, width: int, fmt: str = '.4g') -> str:
        return f'{"never" if x is None else format(x, fmt):>{width}}'
    for key, row in validation['metrics'].items():
        print(f"  {key:<28} {cell(row['predicted'], 11)} {cell(row['measured'], 11)} "
              f"{cell(row['ratio'], 7, '.3g')}")


def add_parser(sub: Any) -> None:
    """Add ``identify``."""
    p = sub.add_parser('identify', help="fit a velocity base's model to its log "
                       '(/cmd_vel, /odom)')
    p.add_argument('bags', nargs='+', help='bag directories or .mcap files')
    p.add_argument('--remap', action='append', metavar='FROM:=TO',
                   help='read /odom or /cmd_vel from the bag topic TO; repeatable')
    p.add_argument('--config', help='the base config: limiter, plant.substeps, '
                   'base.odometry, and the rest of the file written (default: the bag\'s '
                   'recorded config, else the defaults)')
    add_param_arg(p, over='the config the fit starts from (--config, else the bag\'s)',
                  note=': what the fit keeps (limiter, plant.substeps, base.odometry) and the '
                  'rest of --out', example='base.odometry:=truth')
    p.add_argument('--out', metavar='IDENTIFIED.yaml', help='write the full config with the '
                   'fitted base')
    p.add_argument('--json', action='store_true', help='print one JSON object')
    p.add_argument('--plots', metavar='DIR', help='overlay measured and predicted v, omega '
                   'and the path (PNG and PDF)')
    p.add_argument('--tolerant', action='store_true',
                   help='read unfinished bags (recover complete chunks)')
    p.add_argument('--model', metavar='NAME', help='fit this structure only instead of '
                   'choosing by held-out BIC: ' + ', '.join(_structures()))
    p.add_argument('--validate', metavar='BAG2', action='append',
                   help="a closed-loop run of the package's controller on the same base (with "
                   'its recorded config): predict its metrics on the identified base and '
                   'print them against the measured; repeatable (one fit, each run '
                   'predicted; --json: the list validation)')
    p.set_defaults(func=cmd_identify)


def _structures() -> list[str]:
    """Return the structures ``--model`` takes (no compiler loaded: fsmc_ros.core.structures)."""
    from fsmc_ros.core.structures import STRUCTURES
    return list(STRUCTURES)
