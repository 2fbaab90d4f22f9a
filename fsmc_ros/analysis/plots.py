"""
Figures equivalent to the paper's Fig. 6-11, plus s2 and G_hat, for one or several runs.

Headless (matplotlib's Agg backend); every figure is written as PNG and PDF. Several runs
are overlaid in one figure, each with its label.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any
from collections.abc import Callable, Sequence

import numpy as np

from fsmc_ros.analysis.run import Run

# name -> (title, [(y label with unit, [(series getter, line label)])])
Getter = Callable[[Run], tuple[np.ndarray, np.ndarray]]


def _series(key: str) -> Getter:
    def get(run: Run) -> tuple[np.ndarray, np.ndarray]:
        s = run.series
        if key in s:
            return s['t'], s[key]
        for group in run.extra.values():
            if key in group:
                return group['t'], group[key]
        return np.zeros(0), np.zeros(0)
    return get


def _velocity_error(which: str) -> Getter:
    def get(run: Run) -> tuple[np.ndarray, np.ndarray]:
        dyn = run.extra.get('dynamic', {})
        key = 's3' if which == 'v' else 's4'
        if key in dyn:
            return dyn['t'], dyn[key]
        cmd = run.extra.get('cmd_vel')
        if cmd is None:
            return np.zeros(0), np.zeros(0)
        measured = run.series['v' if which == 'v' else 'omega']
        ref = cmd['v_c' if which == 'v' else 'omega_c']
        return cmd['t'], ref - np.interp(cmd['t'], run.series['t'], measured)
    return get


FIGURES = {
    'fig06_commands': ('Kinematic commands (Fig. 6)', [
        ('v_c [m/s]', [(_series('v_c'), 'v_c')]),
        ('omega_c [rad/s]', [(_series('omega_c'), 'omega_c')])]),
    'fig08_position_errors': ('Position errors (Fig. 8)', [
        ('x_e [m]', [(_series('x_e'), 'x_e')]), ('y_e [m]', [(_series('y_e'), 'y_e')])]),
    'fig09_heading_error': ('Heading error (Fig. 9)', [
        ('theta_e [rad]', [(_series('theta_e'), 'theta_e')])]),
    'fig10_torques': ('Wheel torques (Fig. 10)', [
        ('tau_r [N m]', [(_series('tau_r'), 'tau_r')]),
        ('tau_l [N m]', [(_series('tau_l'), 'tau_l')])]),
    'fig11_velocity_errors': ('Velocity errors (Fig. 11)', [
        ('e_v = v_c - v [m/s]', [(_velocity_error('v'), 'e_v')]),
        ('e_omega = omega_c - omega [rad/s]', [(_velocity_error('w'), 'e_omega')])]),
    'sliding_s2_g_hat': ('Sliding surface s2 and switching gain G_hat', [
        ('s2 [m]', [(_series('s2'), 's2')]), ('G_hat [m/s]', [(_series('g_hat'), 'G_hat')])]),
}


def _save(fig, out: Path, name: str) -> list[Path]:
    paths = []
    for ext in ('png', 'pdf'):
        p = out / f'{name}.{ext}'
        fig.savefig(p, dpi=110)
        paths.append(p)
    return paths


# the topics a figure draws from, named in the line that says it was skipped
NEEDS = {
    'fig06_commands': '/cmd_vel', 'fig08_position_errors': '/odom and /reference',
    'fig09_heading_error': '/odom and /reference',
    'fig10_torques': '/wheel_torques or /dynamic_controller/state',
    'fig11_velocity_errors': '/cmd_vel or /dynamic_controller/state',
    'sliding_s2_g_hat': '/kinematic_controller/state',
}


def _draw_route(ax: Any, route: Any, label: str) -> None:
    """Draw a path run's curve, its waypoints and its goal on the XY axes."""
    ax.plot(route.polyline[:, 0], route.polyline[:, 1], ':', color='0.4', lw=1.5,
            label=f'{label}path')
    if len(route.waypoints):
        ax.plot(route.waypoints[:, 0], route.waypoints[:, 1], 'o', ms=5, mfc='none',
                color='0.2', label=f'{label}waypoints')
    ax.plot([route.goal[0]], [route.goal[1]], '*', ms=12, color='tab:red',
            label=f'{label}goal')


def plot_runs(runs: Sequence[Run], out_dir: str | os.PathLike) -> list[Path]:
    """Write every figure for the runs into ``out_dir``; return the files written."""
    return plot_runs_report(runs, out_dir)[0]


def plot_runs_report(runs: Sequence[Run], out_dir: str | os.PathLike
                     ) -> tuple[list[Path], list[str]]:
    """Write the figures; return the files written and one line per figure skipped."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    skipped: list[str] = []
    overlay = len(runs) > 1
    fig, ax = plt.subplots(figsize=(6, 6))
    for run in runs:
        s = run.series
        label = f'{run.name}: ' if overlay else ''
        ax.plot(s['x_r'], s['y_r'], '--', lw=1, label=f'{label}reference')
        ax.plot(s['x'], s['y'], lw=1.2, label=f'{label}robot')
        if run.route is not None:
            _draw_route(ax, run.route, label)
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_title('Path following' if any(r.route is not None for r in runs)
                 else 'Trajectory tracking (Fig. 7)')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    written += _save(fig, out, 'fig07_xy_path')
    plt.close(fig)
    for name, (title, panels) in FIGURES.items():
        fig, axes = plt.subplots(len(panels), 1, figsize=(7, 2.6 * len(panels)), sharex=True,
                                 squeeze=False)
        drawn = False
        for ax, (ylabel, lines) in zip(axes[:, 0], panels):
            for getter, line_label in lines:
                for run in runs:
                    t, y = getter(run)
                    if len(t):
                        ax.plot(t, y, lw=1, label=f'{run.name}' if overlay else line_label)
                        drawn = True
            ax.set_ylabel(ylabel)
            ax.grid(True, alpha=0.3)
            if overlay:
                ax.legend(fontsize=7)
        axes[-1, 0].set_xlabel('t [s]')
        axes[0, 0].set_title(title)
        fig.tight_layout()
        if drawn:
            written += _save(fig, out, name)
        else:
            skipped.append(f'skipped {name}: needs {NEEDS[name]}, not in the bag')
        plt.close(fig)
    return written, skipped
