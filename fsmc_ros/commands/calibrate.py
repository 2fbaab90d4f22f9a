"""
``fsmc calibrate``: a robot's own model and gains in one supervised command (doc/calibrate.md).

Beside the robot's driver (or ``fsmc bringup --plant-only``), on the ROS graph: checks
(odometry alive and at rest, limits within the config's, the operator's word), an
excitation within a radius recorded to ``DIR/excitation``, ``identify``, ``tune`` on the
identified base, a validation run of the config's trajectory with the tuned gains recorded
to ``DIR/validation``, its analysis, and ``DIR/report.md`` with predicted against measured.
Every step is the library function of the existing command; Ctrl-C, a stale odometry or
leaving the radius stops the robot with a zero command and keeps what was recorded.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import signal
import sys
import time
from pathlib import Path
from typing import Any

from fsmc_ros.commands.report import add_param_arg, fmt, overrides_of, UsageError
from fsmc_ros.studies.calibration import (choose_gains, DEFAULT_BUDGET, DEFAULT_RUNS,
                                          NEAR_BEST_SE, NO_DISTURBANCE, predict)

ODOM_WAIT_S = 5.0        # [s] the first odometry must arrive within this
ODOM_TIMEOUT_S = 0.5     # [s] odometry older than this stops the robot
REST_WINDOW_S = 1.0      # [s] the base must be at rest over this before it moves
MIN_FIT_PERCENT = 50.0   # a fit below this on an axis stops the calibration
AGREEMENT = 2.0          # measured steady error within this factor of the prediction
START_LEAD_S = 0.5       # [s] between setting the trajectory's start time and t = 0
BOUND_MARGIN_M = 0.5     # [m] the validation stops beyond its path's extent plus this
DEFAULT_CONFIG = 'real_base.yaml'
# the metrics compared, predicted against measured (fsmc_ros.core.metrics.DEFINITIONS)
COMPARED = ('steady_position_error', 'convergence_time_before_s', 'mean_abs_xe',
            'mean_abs_ye', 'mean_abs_theta_e', 'rms_position_error', 'max_abs_v_c',
            'max_abs_omega_c')


class Stopped(Exception):
    """The calibration stopped on the robot's side (watchdog, node): exit 1 with the report."""


@dataclasses.dataclass
class Plan:
    """What the calibration will do, from the command line and the config."""

    config: Any
    source: str | None          # the --config file (None: the default)
    out: Path
    odom: str
    cmd: str
    stamped: bool
    radius: float
    v_max: float
    omega_max: float
    duration: float
    validation_duration: float
    law: str | None
    budget: int
    runs: int
    seed: int
    baseline: bool

    @property
    def remap(self) -> dict[str, str]:
        """Return the analysis remap of the robot's topics."""
        return {'/odom': self.odom, '/cmd_vel': self.cmd}


# -- the plan and the checks


def _limit(*values: float) -> float:
    return min(float(v) for v in values)


def _remaps(items: list[str] | None) -> tuple[str, str]:
    """Return the robot's odometry and command topics from ``--remap FROM:=TO``."""
    topics = {'/odom': '/odom', '/cmd_vel': '/cmd_vel'}
    for item in items or ():
        src, sep, dst = item.partition(':=')
        src = '/' + src.strip().lstrip('/')
        if not sep or src not in topics or not dst.strip():
            raise UsageError(f'--remap {item}: expected /odom:=TOPIC or /cmd_vel:=TOPIC')
        topics[src] = '/' + dst.strip().lstrip('/')
    return topics['/odom'], topics['/cmd_vel']


def _node_sections(source: str | None) -> dict[str, dict[str, Any]]:
    """Return the node sections of the config file (``kinematic_controller:`` ...)."""
    import yaml
    from fsmc_ros.core.config import find_config
    from fsmc_ros.core.params import Config, flatten
    if source is None:
        return {}
    data = yaml.safe_load(find_config(source).read_text(encoding='utf-8')) or {}
    sections = {key.split('.', 1)[0] for key in flatten(Config())}
    out = {}
    for node, body in data.items():
        if node == '/**' or not isinstance(body, dict) or not isinstance(
                body.get('ros__parameters'), dict):
            continue
        out[node] = {k: v for k, v in body['ros__parameters'].items()
                     if k.split('.', 1)[0] not in sections}
    return out


def make_plan(args: argparse.Namespace) -> Plan:
    """Check the command line against the config; raise UsageError (exit 2) if refused."""
    from fsmc_ros.core.config import load_config
    source = args.config or DEFAULT_CONFIG
    config = load_config(source, overrides_of(args))
    if not config.plant.commands_velocity:
        raise UsageError(f'--config {source}: plant.model {config.plant.model} takes wheel '
                         'torques; calibrate needs a velocity-commanded base (plant.model '
                         'velocity, or mujoco on velocity servos)')
    odom, cmd = _remaps(args.remap)
    v_lim = _limit(config.limits.v_max, config.base.v_max)
    w_lim = _limit(config.limits.omega_max, config.base.omega_max)
    v_max = args.v_max if args.v_max is not None else (
        0.6 * v_lim if math.isfinite(v_lim) else 0.2)
    omega_max = args.omega_max if args.omega_max is not None else (
        0.6 * w_lim if math.isfinite(w_lim) else 0.8)
    for name, value in (('--radius', args.radius), ('--v-max', v_max),
                        ('--omega-max', omega_max), ('--duration', args.duration)):
        if not (value > 0 and math.isfinite(value)):
            raise UsageError(f'{name} = {value:g}: expected a positive number')
    if v_max > v_lim:
        raise UsageError(f'--v-max {v_max:g} m/s is above the config\'s limit {v_lim:g} m/s '
                         '(the lower of limits.v_max and base.v_max)')
    if omega_max > w_lim:
        raise UsageError(f'--omega-max {omega_max:g} rad/s is above the config\'s limit '
                         f'{w_lim:g} rad/s (the lower of limits.omega_max and base.omega_max)')
    if args.duration < 5.0:
        raise UsageError(f'--duration {args.duration:g} s: an identification needs at '
                         'least 5 s')
    if args.budget < 5 or args.runs < 1:
        raise UsageError('--budget must be at least 5 and --runs at least 1')
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f'--out {out}: is a file, expected a directory')
    for name in ('excitation', 'validation', 'baseline'):
        if (out / name).exists():
            raise UsageError(f'--out {out}: already holds a calibration ({out / name} '
                             'exists)')
    stamped = bool(_node_sections(args.config).get('kinematic_controller', {}).get(
        'use_stamped_cmd_vel', True))
    validation = (args.validation_duration if args.validation_duration is not None
                  else config.scenario.duration)
    if validation < 2 * config.scenario.dt:
        raise UsageError(f'--validation-duration {validation:g} s: too short')
    return Plan(config, args.config, out, odom, cmd, stamped, float(args.radius),
                float(v_max), float(omega_max), float(args.duration), float(validation),
                args.law, int(args.budget), int(args.runs), int(args.seed),
                bool(args.baseline))


def start_pose(config: Any) -> tuple[float, float, float]:
    """Return where the config's run starts (the robot's pose at t = 0, as fsmc sim)."""
    from fsmc_ros.core.simulation import build_trajectory
    traj, _ = build_trajectory(config)
    return tuple(float(p) for p in traj.initial_pose(config.scenario.initial_error))


def validation_extent(config: Any, duration: float, here: tuple[float, float]) -> float:
    """Return how far [m] from ``here`` the validation run's start and reference reach."""
    import numpy as np
    from fsmc_ros.core.simulation import build_trajectory
    traj, _ = build_trajectory(config)
    ref = traj.evaluate(np.linspace(0.0, duration, 400))
    x0, y0, _ = start_pose(config)
    far = np.hypot(np.asarray(ref.x_r) - here[0], np.asarray(ref.y_r) - here[1])
    return float(max(np.max(far), math.hypot(x0 - here[0], y0 - here[1])))


def check_robot(link: Any, plan: Plan, yes: bool) -> dict[str, Any]:
    """Check the robot before it moves; raise UsageError (exit 2) with the reason."""
    from fsmc_ros.graph.robot import domain_id, REST_OMEGA, REST_V
    if not link.wait_for_odom(ODOM_WAIT_S):
        raise UsageError(f'no odometry on {plan.odom} within {ODOM_WAIT_S:g} s (is the '
                         f"robot's driver running, on ROS_DOMAIN_ID={domain_id()}?)")
    v, w = link.peak_motion(REST_WINDOW_S)
    if link.odom_age() > ODOM_TIMEOUT_S:
        raise UsageError(f'the odometry on {plan.odom} stopped (last {link.odom_age():.2f} s '
                         'ago)')
    if v > REST_V or w > REST_OMEGA:
        raise UsageError(f'the robot is moving (|v| up to {v:.3g} m/s, |omega| up to '
                         f'{w:.3g} rad/s over {REST_WINDOW_S:g} s): calibrate starts at rest')
    if link.command_subscribers() < 1:
        raise UsageError(f'nothing subscribes to {plan.cmd}: the robot would not move')
    x, y, th = link.pose
    goal = start_pose(plan.config)
    extent = validation_extent(plan.config, plan.validation_duration, (x, y))
    sc = plan.config.scenario
    runs = 'twice (the config as given, then tuned)' if plan.baseline else 'with the tuned gains'
    text = (f'fsmc calibrate: the robot at ({x:.3f}, {y:.3f}, {th:.3f} rad) will move for '
            f'{plan.duration:g} s within {plan.radius:g} m of there (|v| <= {plan.v_max:g} '
            f'm/s, |omega| <= {plan.omega_max:g} rad/s), then drive to ({goal[0]:.3f}, '
            f'{goal[1]:.3f}, {goal[2]:.3f} rad) and follow the {sc.trajectory} of the config '
            f'for {plan.validation_duration:g} s {runs}, up to {extent:.2f} m from there.')
    if yes:
        print(text + ' (--yes)', file=sys.stderr)
    else:
        if not sys.stdin.isatty():
            raise UsageError('no confirmation: stdin is not a terminal (answer the prompt, or '
                             'pass --yes for a scripted run)')
        print(text, file=sys.stderr)
        print('Is that area free, and may the robot move? [y/N] ', end='', file=sys.stderr,
              flush=True)
        answer = sys.stdin.readline()
        if answer.strip().lower() not in ('y', 'yes'):
            raise UsageError('not confirmed: the robot did not move')
    return {'pose': [x, y, th], 'start_pose': list(goal), 'extent_m': extent}


# -- the steps on the robot


class Session:
    """The calibration's processes and what it has found; stops the robot in any case."""

    def __init__(self, link: Any, plan: Plan) -> None:
        self.link = link
        self.plan = plan
        self.logs = plan.out / 'logs'
        self.logs.mkdir(parents=True, exist_ok=True)
        self.procs: dict[str, Any] = {}
        self.report: dict[str, Any] = {'warnings': []}
        self.here = (0.0, 0.0)
        self.icr_offset = 0.0   # [m] the identified centre of rotation (drive_to_start)
        self.series: dict[str, dict[str, Any]] = {}   # measured runs, for the figure

    def warn(self, text: str) -> None:
        """Print a warning line and keep it for the report."""
        print(f'fsmc: warning: {text}', file=sys.stderr)
        self.report['warnings'].append(text)

    def stop_all(self) -> None:
        """Stop the nodes, command zero, then finish the bag (the recorder last)."""
        from fsmc_ros.graph.plan import RECORDER_SIGINT_TIMEOUT
        from fsmc_ros.graph.robot import stop_nodes
        nodes = {k: p for k, p in self.procs.items() if k != 'recorder'}
        if nodes:
            stop_nodes(nodes)
        self.link.hold(0.5)   # a zero command, recorded
        if 'recorder' in self.procs:
            code = stop_nodes({'recorder': self.procs['recorder']},
                              RECORDER_SIGINT_TIMEOUT)['recorder']
            if code not in (0, None):
                self.warn(f'the recorder exited with code {code} (log: '
                          f'{self.logs / "recorder.log"})')
        self.procs = {}

    def _recorder(self, name: str, topics: list[str], config: Any) -> Path:
        """
        Start the recorder on ``topics`` into ``DIR/name``; wait until it records the robot's.

        (The others are recorded once they appear: the caller waits for them.)
        """
        from fsmc_ros.core.config import render_yaml
        from fsmc_ros.graph.plan import GraphError
        from fsmc_ros.graph.robot import node_process
        bag = self.plan.out / name
        params = self.logs / f'{name}_config.yaml'
        params.write_text(render_yaml(config, f'fsmc calibrate: the {name} run'),
                          encoding='utf-8')
        listed = '[' + ', '.join(f"'{t}'" for t in topics) + ']'
        before = self.link.command_subscribers()
        self.procs['recorder'] = node_process('recorder', self.logs / 'recorder.log', [
            '--params-file', str(params), '-p', f'output:={bag}', '-p', f'topics:={listed}',
            '-p', 'run_config:=true'])
        deadline = time.monotonic() + 60.0
        robot = {self.plan.odom, self.plan.cmd}
        while not (robot <= set(self.link.recorder_counts)
                   and self.link.command_subscribers() > before):
            self._check_procs()
            if time.monotonic() > deadline:
                raise GraphError(f'the recorder never subscribed to {", ".join(robot)}')
            self.link.send(0.0, 0.0)
            self.link.spin(0.05)
        return bag

    def _check_procs(self) -> None:
        from fsmc_ros.graph.processes import check_alive
        check_alive(self.procs, self.logs)

    def _guard(self, centre: tuple[float, float], bound: float, what: str) -> str | None:
        if self.link.odom_age() > ODOM_TIMEOUT_S:
            return f'{self.plan.odom} is stale ({self.link.odom_age():.2f} s old)'
        if self.link.distance_from(centre) > bound:
            return f'the robot left the {bound:.2f} m {what} around its start'
        return None

    def excite(self) -> Path:
        """Step 2: the excitation sequence within the limits, recorded to DIR/excitation."""
        from fsmc_ros.core.excitation import Excitation
        from fsmc_ros.core.progress import ProgressBar
        plan, link = self.plan, self.link
        config = plan.config.with_values(**NO_DISTURBANCE)
        bag = self._recorder('excitation', [plan.odom, plan.cmd], config)
        seq = Excitation(v_max=plan.v_max, omega_max=plan.omega_max, duration=plan.duration,
                         seed=plan.seed)
        self.here = link.pose[:2]
        bar = ProgressBar(plan.duration, 'excitation')
        t0 = time.monotonic()
        reason = None
        self.report['excitation'] = {'bag': str(bag), 'planned_s': plan.duration,
                                     'v_max': plan.v_max, 'omega_max': plan.omega_max,
                                     'radius_m': plan.radius, 'seed': plan.seed}
        first: int | None = None
        try:
            while True:
                # one command per odometry message, stamped with it (as a controller's)
                count = link.odom_count
                if not link.wait_for_new_odom(count, ODOM_TIMEOUT_S):
                    reason = f'{plan.odom} is stale ({link.odom_age():.2f} s old)'
                    break
                first = link.stamp_ns if first is None else first
                t = (link.stamp_ns - first) * 1e-9
                if t >= plan.duration:
                    break
                reason = self._guard(self.here, plan.radius, 'radius')
                if reason is None:
                    try:
                        self._check_procs()
                    except Exception as exc:  # noqa: B902 - GraphError: the recorder died
                        reason = str(exc)
                if reason is not None:
                    break
                link.send(*seq.command(t), stamp_ns=link.stamp_ns)
                bar.update(t, f'{plan.duration - t:4.0f} s left, '
                              f'{link.distance_from(self.here):.2f} m from the start')
        finally:
            link.hold(0.3)
            bar.close()
            self.report['excitation']['recorded_s'] = round(time.monotonic() - t0, 3)
            self.stop_all()
        if reason is not None:
            self.report['excitation']['stopped'] = reason
            raise Stopped(f'excitation stopped: {reason}; zero command sent, {bag} kept')
        return bag

    def drive_to_start(self, goal: tuple[float, float, float], bound: float) -> list[float]:
        """Drive to the start pose of the validation run at the excitation's limits."""
        from fsmc_ros.graph.plan import GraphError
        print(f'fsmc calibrate: driving to the start pose ({goal[0]:.3f}, {goal[1]:.3f}, '
              f'{goal[2]:.3f} rad)', file=sys.stderr)
        try:
            left = self.link.drive_to(goal, min(self.plan.v_max, 0.3),
                                      min(self.plan.omega_max, 1.0),
                                      lambda: self._guard(self.here, bound, 'bound'),
                                      icr_offset=self.icr_offset)
        except GraphError as exc:
            raise Stopped(f'drive to the start pose stopped: {exc}') from None
        return list(left)

    def validate(self, name: str, config: Any, bound: float) -> dict[str, Any]:
        """Step 5: the config's trajectory with ``config``'s gains, recorded to DIR/name."""
        from fsmc_ros import topics as tp
        from fsmc_ros.core.config import render_yaml
        from fsmc_ros.core.progress import ProgressBar
        from fsmc_ros.graph.plan import GraphError
        from fsmc_ros.graph.robot import node_process
        plan, link = self.plan, self.link
        run_config = config.with_values(scenario__duration=plan.validation_duration,
                                        **NO_DISTURBANCE)
        goal = start_pose(run_config)
        if not self.link.wait_for_new_odom(self.link.odom_count, 2.0):
            raise Stopped(f'{plan.odom} is stale ({self.link.odom_age():.2f} s old)')
        left = self.drive_to_start(goal, bound)
        params = self.logs / f'{name}_params.yaml'
        sections = _node_sections(plan.source)
        for node in ('trajectory_generator', 'kinematic_controller'):
            sections.setdefault(node, {})['mode'] = 'realtime'
        sections['trajectory_generator']['start_time'] = -1.0
        sections['kinematic_controller']['use_stamped_cmd_vel'] = plan.stamped
        import yaml
        params.write_text(render_yaml(run_config, f'fsmc calibrate: the {name} run') + '\n'
                          + yaml.safe_dump({n: {'ros__parameters': v}
                                            for n, v in sections.items()}, sort_keys=False),
                          encoding='utf-8')
        topics = [plan.odom, plan.cmd, tp.REFERENCE, tp.KINEMATIC_STATE]
        bag = self._recorder(name, topics, run_config)
        remaps = ['-r', f'/odom:={plan.odom}', '-r', f'/cmd_vel:={plan.cmd}']
        for node in ('trajectory_generator', 'kinematic_controller'):
            self.procs[node] = node_process(node, self.logs / f'{name}_{node}.log',
                                            ['--params-file', str(params), *remaps])
        deadline = time.monotonic() + 60.0
        while not {'trajectory_generator', 'kinematic_controller'} <= link.node_names() or \
                not set(topics) <= set(link.recorder_counts):
            self._check_procs()
            if time.monotonic() > deadline:
                missing = sorted(set(topics) - set(link.recorder_counts))
                raise GraphError(f'the {name} run\'s nodes never connected (not recorded: '
                                 f'{", ".join(missing) or "none"})')
            link.spin(0.05)
        start = time.time() + START_LEAD_S
        link.set_parameter('trajectory_generator', 'start_time', start)
        bar = ProgressBar(plan.validation_duration, name)
        reason = None
        try:
            while time.time() < start + plan.validation_duration + 0.2:
                t = time.time() - start
                reason = self._guard(self.here, bound, 'bound')
                if reason is None:
                    try:
                        self._check_procs()
                    except GraphError as exc:
                        reason = str(exc)
                if reason is not None:
                    break
                bar.update(max(t, 0.0), f'{plan.validation_duration - max(t, 0.0):4.0f} s '
                                        'left')
                link.spin(0.05)
        finally:
            bar.close()
            self.stop_all()
        if reason is not None:
            raise Stopped(f'{name} run stopped: {reason}; zero command sent, {bag} kept')
        measured, self.series[name] = measure(bag, plan, start, plan.validation_duration,
                                              run_config.scenario.threshold)
        return {'bag': str(bag), 'start_pose': list(goal), 'start_pose_error': left,
                'measured': measured}


# -- offline: identify, tune, predict, measure


def identify_step(session: Session, bag: Path) -> Any:
    """Step 3: identify the base from the excitation; write identified.yaml and its plots."""
    from fsmc_ros.analysis.run import load_velocity_log
    from fsmc_ros.commands.identify import _plot
    from fsmc_ros.core.config import render_yaml
    from fsmc_ros.core.identify import identify, IdentificationError
    plan = session.plan
    log, _ = load_velocity_log(bag, remap=plan.remap)
    try:
        result = identify([log], plan.config)
    except IdentificationError as exc:
        session.report['identification'] = {'error': str(exc)}
        raise Stopped(f'identification refused the excitation log: {exc}') from None
    for line in result.warnings:
        session.warn(f'identify: {line}')
    out = plan.out / 'identified.yaml'
    header = (f'fsmc calibrate: the base fitted to {bag} (fit v {result.fit_percent_v:.1f} %, '
              f'omega {result.fit_percent_omega:.1f} % on the held-out third); the rest from '
              f'{plan.source or DEFAULT_CONFIG}.')
    out.write_text(render_yaml(result.config, header) + result.residual_yaml(),
                   encoding='utf-8')
    figures = _plot(result, str(plan.out / 'figures'))
    summary = result.to_dict()
    summary.update(file=str(out), figures=figures)
    session.icr_offset = float(result.config.base.icr_offset)
    session.report['identification'] = summary
    print(f'fsmc calibrate: identified {out}: fit v {result.fit_percent_v:.1f} %, omega '
          f'{result.fit_percent_omega:.1f} %', file=sys.stderr)
    poor = [f'{axis} {fit:.1f} %' for axis, fit in (('v', result.fit_percent_v),
                                                    ('omega', result.fit_percent_omega))
            if not fit >= MIN_FIT_PERCENT]
    if poor:
        raise Stopped(f'poor fit ({", ".join(poor)} < {MIN_FIT_PERCENT:g} %): the model does '
                      'not explain the robot; not tuned')
    return result


def tune_step(session: Session, identified: Any) -> tuple[Any, dict[str, Any]]:
    """
    Step 4: tune on the identified base, choose by the validation run's prediction.

    Write tuned.yaml with the chosen gains (:func:`~fsmc_ros.studies.calibration.choose_gains`:
    the tune's finalists or the config's own); return the tune's result and the choice.
    """
    from fsmc_ros.studies.tune import render_params, tune
    plan = session.plan
    print(f'fsmc calibrate: tuning on the identified base ({plan.budget} evaluations x '
          f'{plan.runs} runs)', file=sys.stderr)
    result = tune(identified.config, laws=[plan.law] if plan.law else None,
                  budget=plan.budget, seed=plan.seed, runs=plan.runs,
                  validation_runs=plan.runs, progress=True)
    choice = choose_gains(identified.config, result, plan.validation_duration, identified)
    chosen = choice['candidates'][choice['chosen']]
    rows = [{'name': c['name'], 'law': c['law'], 'gains': c['gains'],
             'training_cost': c['training_cost'],
             'steady_position_error': c['prediction']['metrics'].get('steady_position_error'),
             'spread': c['prediction']['spread'].get('steady_position_error')}
            for c in choice['candidates']]
    note = (f"Chosen by fsmc calibrate: {chosen['name']} ({chosen['law']}), the lowest steady "
            f"error predicted on its validation run among {len(rows)} candidates "
            f"({fmt(rows[choice['chosen']]['steady_position_error'])} m).")
    out = plan.out / 'tuned.yaml'
    out.write_text(render_params(result, plan.source or DEFAULT_CONFIG, choice['config'], note),
                   encoding='utf-8')
    s = result.summary()
    session.report['tune'] = {
        'file': str(out), 'law_before': s['law_before'], 'law': chosen['law'],
        'gains_before': s['gains_before'], 'gains': chosen['gains'],
        'tune_law': s['law'], 'tune_gains': s['gains'],
        'validation_cost_before': s['validation_cost_before'],
        'validation_cost_after': s['validation_cost_after'],
        'validation_before': s['validation_before'], 'validation_after': s['validation_after'],
        'choice': {'chosen': chosen['name'], 'candidates': rows,
                   'near_best_se': NEAR_BEST_SE},
        'budget': plan.budget, 'runs': plan.runs, 'wall_s': result.wall_s}
    if chosen['name'] == 'config':
        tuned_steady = rows[0]['steady_position_error']
        session.warn(f"the config's gains are predicted best on this run's steady error "
                     f"({fmt(rows[-1]['steady_position_error'])} m against "
                     f"{fmt(tuned_steady)} m for the tune's best): tuned.yaml keeps them, on "
                     'the identified base (the tune weighs the study\'s scenarios, cost J)')
    return result, choice


def measure(bag: Path, plan: Plan, start: float, duration: float,
            threshold: float) -> tuple[dict[str, Any], dict[str, Any]]:
    """
    Analyse a validation bag (fsmc analyze's reader) over the run's own time span.

    Return its metrics and its series, t = 0 at the start of the trajectory.
    """
    import numpy as np
    from fsmc_ros.analysis.run import load_run, WALL_CLOCK_S
    from fsmc_ros.bag import BagReader, read_arrays
    from fsmc_ros.core.metrics import compute_metrics
    run = load_run(bag, remap=plan.remap)
    with BagReader(bag) as reader:
        odom = read_arrays(reader, [plan.odom])[plan.odom]
    stamps = odom.get('stamp', odom['t'])
    origin = float(stamps[0]) if stamps[0] > WALL_CLOCK_S else 0.0
    t0 = start - origin
    t = run.series['t']
    keep = (t >= t0 - 1e-6) & (t <= t0 + duration + 1e-6)
    series = {k: np.asarray(v)[keep] for k, v in run.series.items()}
    series['t'] = series['t'] - t0
    metrics = compute_metrics(series, (math.inf, math.inf), threshold)
    metrics['samples'] = int(np.count_nonzero(keep))
    return metrics, series


# -- the report


def _pick(metrics: dict[str, Any] | None) -> dict[str, Any]:
    return {k: (metrics or {}).get(k) for k in COMPARED}


def agreement(predicted: float | None, measured: float | None) -> float | None:
    """Return measured / predicted steady error (None when either is missing)."""
    if predicted is None or measured is None or not predicted > 0:
        return None
    return float(measured) / float(predicted)


def _residual_text(residual: dict[str, Any]) -> str:
    """Return the residual noise in one phrase: RMS and bandwidth per axis, and its source."""
    if not residual:
        return 'none identified'
    v, w = residual.get('v', {}), residual.get('omega', {})
    return (f"v {v.get('rms', 0.0):.3g} m/s RMS to {v.get('bandwidth', 0.0):.3g} Hz, omega "
            f"{w.get('rms', 0.0):.3g} rad/s RMS to {w.get('bandwidth', 0.0):.3g} Hz, from the "
            f"excitation's {v.get('source', '')} residual")


def write_report(session: Session, status: str, code: int) -> None:
    """Write DIR/report.json and DIR/report.md from what the calibration found so far."""
    plan, rep = session.plan, session.report
    rep.update(status=status, exit_code=code, out=str(plan.out),
               config=plan.source or DEFAULT_CONFIG, topics={'odom': plan.odom,
                                                             'cmd_vel': plan.cmd})
    (plan.out / 'report.json').write_text(json.dumps(rep, indent=1, sort_keys=True,
                                                     default=str) + '\n', encoding='utf-8')
    lines = [f'# fsmc calibrate: {plan.out}', '', f'**{status}** (exit {code})', '',
             f'Config: `{plan.source or DEFAULT_CONFIG}`; robot topics `{plan.odom}`, '
             f'`{plan.cmd}`.', '']
    ex = rep.get('excitation')
    if ex:
        lines += ['## Excitation', '',
                  f"{ex.get('recorded_s', 0):.1f} s of {ex['planned_s']:g} s within "
                  f"{ex['radius_m']:g} m, |v| <= {ex['v_max']:g} m/s, |omega| <= "
                  f"{ex['omega_max']:g} rad/s (seed {ex['seed']}): `{ex['bag']}`"
                  + (f"; stopped: {ex['stopped']}" if ex.get('stopped') else ''), '']
    ident = rep.get('identification')
    if ident and 'error' not in ident:
        lines += ['## Identified base (`identified.yaml`)', '',
                  '| parameter | value | 95 % interval |', '|---|---|---|']
        for key, value in ident.items():
            if not key.startswith('base.'):
                continue
            iv = ident['intervals'].get(key)
            name = key.split('.', 1)[1]
            cell = (f'[{iv[0]:.4g}, {iv[1]:.4g}]' if iv else
                    'not identifiable (kept)' if name in ident['not_identifiable'] else '')
            lines.append(f'| `{key}` | {value:.4g} | {cell} |')
        lines += ['', f"Fit on the held-out third: v {ident['fit_percent_v']:.1f} %, omega "
                      f"{ident['fit_percent_omega']:.1f} %; total delay "
                      f"{ident['delay_total_s']:.4g} s; wheel_separation_multiplier "
                      f"{ident['wheel_separation_multiplier']:.4g}. Figures: `figures/`.", '']
    elif ident:
        lines += ['## Identification', '', ident['error'], '']
    tune = rep.get('tune')
    if tune:
        lines += ['## Gains (`tuned.yaml`)', '',
                  f"law {tune['law_before']} -> {tune['law']} ({tune['budget']} evaluations "
                  f"x {tune['runs']} runs, {tune['wall_s']:.1f} s)", '',
                  '| gain | before | after |', '|---|---|---|']
        for name, g in tune['gains'].items():
            before = tune['gains_before'].get(name)
            lines.append(f'| `kinematic.{name}` | {fmt(before)} | {g:.4g} |')
        lines += ['', f"Tune's validation cost J (the study's scenarios on the identified "
                      f"base): {tune['validation_cost_before']:.4f} -> "
                      f"{tune['validation_cost_after']:.4f} (its best).", '']
        choice = tune.get('choice')
        if choice:
            lines += [f"Chosen: **{choice['chosen']}**, the lowest steady error predicted on "
                      "the validation run (with the model's own error) among the tune's "
                      f"last population within {choice['near_best_se']:g} standard errors "
                      "of its best training cost J, and the config's own gains:", '',
                      '| candidate | law | training J | predicted steady error [m] | '
                      'over the seeds [m] |', '|---|---|---|---|---|']
            for c in choice['candidates']:
                spread = c.get('spread')
                cell = f'{fmt(spread[0])} to {fmt(spread[1])}' if spread else ''
                cost = '' if c['training_cost'] is None else fmt(c['training_cost'], 4)
                lines.append(f"| {c['name']} | {c['law']} | {cost} | "
                             f"{fmt(c['steady_position_error'])} | {cell} |")
            lines.append('')
    pred = rep.get('prediction')
    if pred:
        val = rep.get('validation', {})
        cols = [('predicted, config, noise-free', pred.get('before_noise_free')),
                ('predicted + residual, config', pred.get('before')),
                ('predicted, tuned, noise-free', pred.get('after_noise_free')),
                ('predicted + residual, tuned', pred.get('after'))]
        if 'baseline' in val:
            cols.append(('measured, config', val['baseline'].get('measured')))
        if 'tuned' in val:
            cols.append(('measured, tuned', val['tuned'].get('measured')))
        lines += ['## Validation run: predicted against measured', '',
                  f"The config's {rep.get('trajectory', '')} for "
                  f'{plan.validation_duration:g} s from the start pose; predicted: the '
                  'identified base simulated (fsmc sim), noise-free, and with the model\'s '
                  'own error as noise (`disturbance.dv`, `domega`: '
                  + _residual_text(pred.get('residual') or {})
                  + f"; each metric's median over {pred.get('seeds', 0)} seeds); measured: "
                  "the robot's odometry (`validation/`"
                  + (', `baseline/`' if 'baseline' in val else '') + ').',
                  '', '| metric | ' + ' | '.join(c for c, _ in cols) + ' |',
                  '|---|' + '---|' * len(cols)]
        for key in COMPARED:
            cells = [fmt((m or {}).get(key)) for _, m in cols]
            lines.append(f'| `{key}` | ' + ' | '.join(cells) + ' |')
        for label, key in (('config', 'before'), ('tuned', 'after')):
            spread = (pred.get(f'spread_{key}') or {}).get('steady_position_error')
            if spread:
                median = (pred.get(key) or {}).get('steady_position_error')
                free = (pred.get(key + '_noise_free') or {}).get('steady_position_error')
                lines += ['', f'Steady error predicted with the residual, {label}: '
                              f'{fmt(median)} m (median; {fmt(spread[0])} to {fmt(spread[1])} '
                              f'm over the seeds; noise-free {fmt(free)} m).']
        ag = rep.get('agreement', {})
        ratio = ag.get('ratio')
        if ratio is not None:
            free = ag.get('ratio_noise_free')
            lines += ['', f'Steady error measured / predicted (with the residual): {ratio:.3g} '
                          f'(agrees within {AGREEMENT:g}x: {"yes" if ag["within"] else "NO"}'
                          + (f'; noise-free: {free:.3g}, not checked' if free is not None
                             else '') + ').']
        lines.append('')
    if rep['warnings']:
        lines += ['## Warnings', ''] + [f'- {w}' for w in rep['warnings']] + ['']
    (plan.out / 'report.md').write_text('\n'.join(lines), encoding='utf-8')
    _figure(session)


def _figure(session: Session) -> None:
    """Predicted against measured position error and path of the validation run."""
    series = session.report.pop('_series', None)
    if not series:
        return
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for label, s in series.items():
        err = np.hypot(s['x_e'], s['y_e'])
        axes[0].semilogy(s['t'], np.maximum(err, 1e-6), label=label, lw=1.0)
        axes[1].plot(s['x'], s['y'], label=label, lw=1.0)
    first = next(iter(series.values()))
    axes[1].plot(first['x_r'], first['y_r'], 'k:', lw=0.8, label='reference')
    axes[0].set_xlabel('t [s]')
    axes[0].set_ylabel('position error [m]')
    axes[1].set_xlabel('x [m]')
    axes[1].set_ylabel('y [m]')
    axes[1].set_aspect('equal', adjustable='datalim')
    for ax in axes:
        ax.legend(fontsize=8)
    fig.tight_layout()
    out = session.plan.out / 'figures'
    out.mkdir(parents=True, exist_ok=True)
    for ext in ('png', 'pdf'):
        fig.savefig(out / f'validation.{ext}')
    plt.close(fig)


def _print_summary(session: Session) -> None:
    rep = session.report
    pred, val = rep.get('prediction', {}), rep.get('validation', {})
    print(f'fsmc calibrate: {session.plan.out}')
    if 'tune' in rep:
        t = rep['tune']
        choice = t.get('choice') or {}
        which = (f"; {choice['chosen']}, the best predicted on this run of "
                 f"{len(choice['candidates'])} candidates" if choice else '')
        print(f"  gains ({t['law']}{which}): " + ', '.join(
            f"{n} {fmt(t['gains_before'].get(n))} -> {g:.4g}" for n, g in t['gains'].items()))
    rows = [('config, noise-free', pred.get('before_noise_free')),
            ('config, predicted', pred.get('before')),
            ('tuned, noise-free', pred.get('after_noise_free')),
            ('tuned, predicted', pred.get('after'))]
    if 'baseline' in val:
        rows.append(('config, measured', val['baseline']['measured']))
    if 'tuned' in val:
        rows.append(('tuned, measured', val['tuned']['measured']))
    print(f"  {'validation run':<20}{'steady err [m]':>16}{'converged [s]':>15}"
          f"{'max |v_c|':>11}{'max |w_c|':>11}")
    for label, m in rows:
        if m:
            print(f'  {label:<20}{fmt(m.get("steady_position_error")):>16}'
                  f'{fmt(m.get("convergence_time_before_s"), 3):>15}'
                  f'{fmt(m.get("max_abs_v_c"), 3):>11}{fmt(m.get("max_abs_omega_c"), 3):>11}')
    if pred.get('residual'):
        print("  predicted: with the model's own error as noise ("
              f"{_residual_text(pred['residual'])}), median of {pred.get('seeds')} seeds")
    ag = rep.get('agreement')
    if ag and ag.get('ratio') is not None:
        spread = (pred.get('spread_after') or {}).get('steady_position_error')
        print(f"  steady error measured / predicted {ag['ratio']:.3g} "
              f"({'within' if ag['within'] else 'NOT within'} {AGREEMENT:g}x"
              + (f'; the seeds predict {fmt(spread[0])} to {fmt(spread[1])} m' if spread else '')
              + (f"; noise-free {ag['ratio_noise_free']:.3g}"
                 if ag.get('ratio_noise_free') is not None else '') + ')')
    print(f'  wrote {session.plan.out}/report.md, report.json, identified.yaml, tuned.yaml')


def run_calibration(session: Session) -> int:
    """Run steps 2 to 6 after the checks; return the exit code (then write the report)."""
    plan = session.plan
    rep = session.report
    rep['trajectory'] = plan.config.scenario.trajectory
    bag = session.excite()
    identified = identify_step(session, bag)
    _, choice = tune_step(session, identified)
    chosen = choice['config']
    # noise-free, and with the identified model's own error as noise (the one checked)
    free0, _ = predict(identified.config, plan.validation_duration)
    free1, s_free = predict(chosen, plan.validation_duration)
    noisy0 = choice['candidates'][-1]['prediction']            # the config's own gains
    noisy1 = choice['candidates'][choice['chosen']]['prediction']
    before, after, s_after = noisy0['metrics'], noisy1['metrics'], noisy1['series']
    rep['prediction'] = {
        'before': _pick(before), 'after': _pick(after),
        'before_noise_free': _pick(free0), 'after_noise_free': _pick(free1),
        'spread_before': {k: noisy0['spread'].get(k) for k in COMPARED},
        'spread_after': {k: noisy1['spread'].get(k) for k in COMPARED},
        'steady_before': noisy0['steady'], 'steady_after': noisy1['steady'],
        'seeds': noisy1['seeds'],
        'residual': {k: r.to_dict() for k, r in identified.residual.items()}}
    series = {'predicted (tuned, noise-free)': s_free, 'predicted (tuned, residual)': s_after}
    extent = validation_extent(plan.config, plan.validation_duration, session.here)
    bound = max(extent, plan.radius) + BOUND_MARGIN_M
    rep['validation'] = {}
    if plan.baseline:
        base = session.validate('baseline', plan.config, bound)
        base['measured_compared'] = _pick(base['measured'])
        rep['validation']['baseline'] = base
    run = session.validate('validation', chosen, bound)
    rep['validation']['tuned'] = run
    rep['validation']['tuned']['params'] = str(plan.out / 'tuned.yaml')
    ratio = agreement(after.get('steady_position_error'),
                      run['measured'].get('steady_position_error'))
    within = ratio is not None and 1.0 / AGREEMENT <= ratio <= AGREEMENT
    rep['agreement'] = {'ratio': ratio, 'within': within, 'factor': AGREEMENT,
                        'ratio_noise_free': agreement(
                            free1.get('steady_position_error'),
                            run['measured'].get('steady_position_error'))}
    if not within:
        measured = run['measured'].get('steady_position_error')
        session.warn(f'the measured steady error {fmt(measured)} m is not within '
                     f'{AGREEMENT:g}x of the predicted '
                     f'{fmt(after.get("steady_position_error"))} m')
    for name, label in (('baseline', 'measured (config)'), ('validation', 'measured (tuned)')):
        if name in session.series:
            series[label] = session.series[name]
    rep['_series'] = series
    return 0 if within else 1


# How each stopping signal is reported, with its exit code (128 + the signal's number).
STOP_SIGNALS = {signal.SIGINT: ('interrupted (Ctrl-C)', 130),
                signal.SIGTERM: ('terminated (SIGTERM)', 143)}


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Run the supervised calibration; return 0, 1 (stopped or no agreement), 2, 130 or 143."""
    from fsmc_ros.graph.robot import interrupt_on_stop_signals
    plan = make_plan(args)
    # SIGINT and SIGTERM both stop the robot with a zero command
    with interrupt_on_stop_signals() as received:
        return _calibrate_robot(plan, args.yes, received)


def _calibrate_robot(plan: Plan, yes: bool, received: list[int]) -> int:
    """Run :func:`cmd_calibrate`'s session on the robot; ``received``: the signals caught."""
    from fsmc_ros.graph.plan import GraphError
    from fsmc_ros.graph.robot import RobotLink
    link = RobotLink(plan.odom, plan.cmd, plan.stamped)
    try:
        checked = check_robot(link, plan, yes)
        plan.out.mkdir(parents=True, exist_ok=True)
        session = Session(link, plan)
        session.report['checks'] = checked
        status, code = 'calibrated', 0
        try:
            code = run_calibration(session)
            status = ('calibrated: the validation run agrees with the prediction' if code == 0
                      else 'calibrated, but the validation run does not agree with the '
                           'prediction')
        except Stopped as exc:
            status, code = f'stopped: {exc}', 1
        except GraphError as exc:
            status, code = f'stopped: {exc}', 1
        except KeyboardInterrupt:
            how, code = STOP_SIGNALS[received[0] if received else signal.SIGINT]
            status = f'stopped: {how}; zero command sent'
        finally:
            try:
                session.stop_all()
            except KeyboardInterrupt:
                session.stop_all()
        write_report(session, status, code)
        if 'prediction' in session.report:
            _print_summary(session)
        if code != 0:
            stopped = code in {c for _, c in STOP_SIGNALS.values()}
            print(f'fsmc: {"interrupted" if stopped else "error"}: {status} (report: '
                  f'{plan.out / "report.md"})', file=sys.stderr)
        return code
    finally:
        link.close()


def add_parser(subparsers: Any) -> None:
    """Add ``calibrate``."""
    from fsmc_ros.core.params import LAWS
    p = subparsers.add_parser('calibrate', help="a robot's own model and gains in one "
                              'supervised command: excite, identify, tune, validate, report')
    p.add_argument('--out', required=True, metavar='DIR', help='directory of the results')
    p.add_argument('--config', help=f'the base config (default config/{DEFAULT_CONFIG})')
    add_param_arg(p)
    p.add_argument('--remap', action='append', metavar='FROM:=TO',
                   help="the robot's topics: /odom:=TOPIC, /cmd_vel:=TOPIC; repeatable")
    p.add_argument('--radius', type=float, default=1.5,
                   help='free radius of the excitation around the start [m] (default 1.5)')
    p.add_argument('--v-max', type=float, help='largest |v| of the excitation [m/s] (default '
                   "0.6 x the config's limit)")
    p.add_argument('--omega-max', type=float, help='largest |omega| of the excitation '
                   "[rad/s] (default 0.6 x the config's limit)")
    p.add_argument('--duration', type=float, default=60.0,
                   help='length of the excitation [s] (default 60)')
    p.add_argument('--validation-duration', type=float,
                   help="length of the validation run [s] (default the config's "
                        'scenario.duration)')
    p.add_argument('--law', choices=LAWS, help="the law tuned (default the config's)")
    p.add_argument('--budget', type=int, default=DEFAULT_BUDGET,
                   help='cost evaluations of the tune (default 400)')
    p.add_argument('--runs', type=int, default=DEFAULT_RUNS,
                   help='runs per evaluation of the tune (default 200)')
    p.add_argument('--seed', type=int, default=0,
                   help='seed of the excitation and the tune (default 0)')
    p.add_argument('--baseline', action='store_true',
                   help='also run the config as given on the robot first, to measure the '
                        'gains before as well as after')
    p.add_argument('--yes', action='store_true',
                   help='the free radius is confirmed (scripted runs; no prompt)')
    p.set_defaults(func=cmd_calibrate)
