"""
Load a recorded run (bag) into the time series the metrics module and the plots use.

Time base: the header stamps. Sim-time bags (lockstep graph, ``fsmc sim --out``) start at
0 and are used as they are; wall-clock stamps (a realtime graph, a robot) are shifted so
that t = 0 at the first ``/odom`` message. The tracking errors are recomputed from
``/odom`` and ``/reference`` with eq. (8) (the reference interpolated at the odometry
stamps), so a bag without the controllers' ``~/state`` topics can still be analysed.

A robot's log names its topics after the base (``/diff_drive_controller/odom``): ``remap``
maps each topic the analysis reads (``/odom``, ``/reference``, ``/cmd_vel``, ...) to the
bag's name for it, like a ROS remap. ``/cmd_vel`` may be Twist or TwistStamped; commands
stamped like the odometry (one per step: lockstep, offline) are taken as they are, others
(a realtime controller stamps them with its own clock) as the command in force at each
odometry time (zero-order hold). Torques and controller states are used only where
recorded; every other topic is ignored.
A velocity base's ``/simulated_plant/ground_truth`` gives ``x_true``, ``y_true``,
``theta_true`` on the same time base.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
from typing import Any
from collections.abc import Mapping

import numpy as np

from fsmc_ros import topics as tp
from fsmc_ros.bag import BagError, BagReader, read_arrays
from fsmc_ros.bag.runconfig import bag_config
from fsmc_ros.core.config import Config
from fsmc_ros.core.kinematic import error_posture
from fsmc_ros.core.mathlib import ARRAY
from fsmc_ros.core.metrics import compute_metrics, path_metrics
from fsmc_ros.core.progress import ProgressBar
from fsmc_ros.core.params import PathParams
from fsmc_ros.core.path import polyline_length

PROGRESS_MIN_CHUNKS = 50  # bags with more chunks than this show a progress bar on stderr
WALL_CLOCK_S = 1e6  # stamps above this are wall-clock time, not sim time [s]
REQUIRED = (tp.ODOM, tp.REFERENCE)
OPTIONAL = (tp.CMD_VEL, tp.WHEEL_TORQUES, tp.KINEMATIC_STATE, tp.DYNAMIC_STATE,
            tp.DISTURBANCE, tp.GROUND_TRUTH)
TYPES = {tp.ODOM: ('nav_msgs/msg/Odometry',), tp.REFERENCE: ('nav_msgs/msg/Odometry',),
         tp.CMD_VEL: ('geometry_msgs/msg/Twist', 'geometry_msgs/msg/TwistStamped'),
         tp.WHEEL_TORQUES: ('std_msgs/msg/Float64MultiArray',),
         tp.KINEMATIC_STATE: ('std_msgs/msg/Float64MultiArray',),
         tp.DYNAMIC_STATE: ('std_msgs/msg/Float64MultiArray',),
         tp.DISTURBANCE: ('std_msgs/msg/Float64MultiArray',),
         tp.GROUND_TRUTH: ('geometry_msgs/msg/PoseStamped',)}


class _Progress:
    """A reader proxy that shows a progress bar on stderr while its chunks are decoded."""

    def __init__(self, reader: BagReader, label: str) -> None:
        self._reader = reader
        self._label = label
        self.total = reader.chunk_count

    def __getattr__(self, name: str):
        return getattr(self._reader, name)

    def chunk_buffers(self, channels=None):
        """
        Yield the reader's chunks, updating the bar as they go.

        Chunks without the wanted topics are skipped by the reader; they count as done.
        """
        bar = ProgressBar(self.total, self._label)
        for i, item in enumerate(self._reader.chunk_buffers(channels), 1):
            bar.update(min(i, self.total))
            yield item
        bar.update(self.total)
        bar.close()


@dataclasses.dataclass
class Run:
    """The series of one bag: ``series['x_e']`` etc., all on the ``/odom`` time base."""

    name: str
    series: dict[str, np.ndarray]
    extra: dict[str, dict[str, np.ndarray]]
    config: Config | None = None  # the run's Config, when the bag records it
    topics: dict[str, str] = dataclasses.field(default_factory=dict)  # analysis -> bag name
    route: BagRoute | None = None   # a path run: its route (the last one of the bag)

    def metrics(self, disturbance_window: tuple[float, float], threshold: float,
                path: PathParams = PathParams()) -> dict:
        """Compute the Table 1 metrics of this run, and of a path run the path metrics."""
        out = compute_metrics(self.series, disturbance_window, threshold)
        if self.route is not None:
            r = self.route
            m = path_metrics(self.series, r.polyline, r.goal, r.goal_yaw, r.end_s,
                             polyline_length(r.polyline), path.goal_tolerance,
                             path.goal_speed_tolerance, path.yaw_goal_tolerance,
                             path.settle_time, path.goal_omega_tolerance)
            m['path_duration_s'] = r.duration_s
            out.update(m)
        return out


@dataclasses.dataclass
class BagRoute:
    """
    The route of a path run, from the latched topics of the trajectory generator.

    ``polyline`` (M, 2) [m] from ``reference_path``, ``waypoints`` (N, 2) from
    ``route_waypoints`` (empty if not recorded), ``goal`` and ``goal_yaw`` (None: the
    all-zero quaternion) from ``goal``, whose stamp is ``end_s`` (when the reference stops
    at the goal); ``start_s`` is the stamp of the ``reference_path`` (the route's t = 0)
    [s, on the run's time base: from the first /odom for wall-clock bags].
    """

    polyline: np.ndarray
    waypoints: np.ndarray
    goal: tuple[float, float]
    goal_yaw: float | None
    start_s: float
    end_s: float
    duration_s: float    # end - start, from the integer stamps [s]


def _last_messages(reader: BagReader, topics: list[str]) -> dict[str, dict[str, Any]]:
    """Return the last message of each topic, decoded (the latched route topics are small)."""
    from fsmc_ros.bag import cdr
    last: dict[str, tuple[str, bytes]] = {}
    for topic, type_name, data, _, _ in reader.messages(topics):
        last[topic] = (type_name, data)
    return {topic: cdr.decode(type_name, data) for topic, (type_name, data) in last.items()}


def _ns(stamp: dict[str, int]) -> int:
    return int(stamp['sec']) * 1_000_000_000 + int(stamp['nanosec'])


def _xy(path_msg: dict[str, Any] | None) -> np.ndarray:
    if not path_msg:
        return np.zeros((0, 2))
    return np.array([(p['pose']['position']['x'], p['pose']['position']['y'])
                     for p in path_msg['poses']], dtype=float).reshape(-1, 2)


def _bag_route(reader: BagReader, origin_ns: float) -> BagRoute | None:
    """Return the route of a path run (a ``goal`` topic in the bag), else None."""
    # only this package's route topics (a robot's log may have a /goal of another kind)
    topics = [t for t in (tp.GOAL, tp.REFERENCE_PATH, tp.WAYPOINTS) if t in reader.topics
              and _normal(reader.topics[t].type) == tp.TYPES[t]]
    if tp.GOAL not in topics or tp.REFERENCE_PATH not in topics:
        return None
    msgs = _last_messages(reader, topics)
    goal = msgs.get(tp.GOAL)
    polyline = _xy(msgs.get(tp.REFERENCE_PATH))
    if goal is None or len(polyline) == 0:
        return None
    p, q = goal['pose']['position'], goal['pose']['orientation']
    norm = q['x'] ** 2 + q['y'] ** 2 + q['z'] ** 2 + q['w'] ** 2
    yaw = (math.atan2(2.0 * (q['w'] * q['z'] + q['x'] * q['y']),
                      1.0 - 2.0 * (q['y'] ** 2 + q['z'] ** 2)) if norm > 1e-12 else None)
    start = _ns(msgs[tp.REFERENCE_PATH]['header']['stamp'])
    end = _ns(goal['header']['stamp'])
    return BagRoute(polyline, _xy(msgs.get(tp.WAYPOINTS)), (p['x'], p['y']), yaw,
                    (start - origin_ns) / 1e9, (end - origin_ns) / 1e9, (end - start) / 1e9)


def _interp_angle(t: np.ndarray, tp_: np.ndarray, a: np.ndarray) -> np.ndarray:
    return np.interp(t, tp_, np.unwrap(a))


SAME_TIME_S = 1e-6  # header stamps vs log times of one sample (float64 of epoch seconds) [s]


def _same_times(a: np.ndarray, b: np.ndarray) -> bool:
    return len(a) == len(b) and bool(np.all(np.abs(a - b) <= SAME_TIME_S))


def _held(t: np.ndarray, ts: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, ...]:
    """
    Return the columns of ``values`` (stamped ``ts``) in force at each time of ``t``.

    Zero-order hold: the latest value at or before each time; before the first value, the
    first one.
    """
    order = np.argsort(ts, kind='stable')
    idx = np.clip(np.searchsorted(ts[order], t, side='right') - 1, 0, len(ts) - 1)
    values = values[order][idx]
    return tuple(values[:, i] for i in range(values.shape[1]))


def _on_time_base(t: np.ndarray, ts: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, ...]:
    """
    Resample a topic's values at the odometry times.

    One value per odometry message (lockstep, offline) is taken as it is; otherwise the
    latest value at each time (zero-order hold).
    """
    if len(ts) != len(t):
        return _held(t, ts, values)
    return tuple(values[:, i] for i in range(values.shape[1]))


def parse_remap(items: list | None = None) -> dict[str, str]:
    """Parse ``FROM:=TO`` remap arguments (ROS syntax) into {analysis topic: bag topic}."""
    out: dict[str, str] = {}
    for item in items or ():
        src, sep, dst = str(item).partition(':=')
        if not sep or not src or not dst:
            raise BagError(f'remap {item!r} is not FROM:=TO')
        src, dst = ('/' + src.lstrip('/')), dst
        if src not in REQUIRED + OPTIONAL:
            raise BagError(f'remap {item!r}: the analysis reads no topic {src} (it reads '
                           f'{", ".join(REQUIRED + OPTIONAL)})')
        out[src] = dst
    return out


def _normal(type_name: str) -> str:
    parts = type_name.split('/')
    return f'{parts[0]}/msg/{parts[1]}' if len(parts) == 2 else type_name


def load_run(path: str | os.PathLike, tolerant: bool = False,
             remap: Mapping[str, str] | None = None) -> Run:
    """Read a bag into a :class:`Run`; raises ``BagError`` naming what is missing."""
    path = Path(path)
    names = {topic: dict(remap or {}).get(topic, topic) for topic in REQUIRED + OPTIONAL}
    with BagReader(path, tolerant=tolerant) as reader:
        missing = [names[t] + (f' (for {t})' if names[t] != t else '')
                   for t in REQUIRED if names[t] not in reader.topics]
        if missing:
            raise BagError(f'{path}: no {" or ".join(missing)} topic; analysis needs '
                           f'{", ".join(REQUIRED)} (use --remap FROM:=TO for other names)')
        present = {}
        for topic in REQUIRED + OPTIONAL:
            info = reader.topics.get(names[topic])
            if info is None:
                continue
            if _normal(info.type) not in TYPES[topic]:
                if topic in REQUIRED:
                    raise BagError(f'{path}: {names[topic]} is {info.type}, analysis needs '
                                   f'{" or ".join(TYPES[topic])}')
                continue  # an optional topic of another type is not this package's
            present[topic] = names[topic]
        config = bag_config(reader)
        source = reader
        if reader.chunk_count > PROGRESS_MIN_CHUNKS:
            source = _Progress(reader, f'reading {path.name}')
        raw = read_arrays(source, list(present.values()))
        odom_raw = raw[present[tp.ODOM]]
        t_first = odom_raw.get('stamp', odom_raw['t'])
        first = float(t_first[0]) if len(t_first) else 0.0  # the origin, as below
        route = _bag_route(reader, first * 1e9 if first > WALL_CLOCK_S else 0.0)
    arrays = {topic: raw[name] for topic, name in present.items()}
    odom, ref = arrays[tp.ODOM], arrays[tp.REFERENCE]
    if len(odom['t']) < 2 or len(ref['t']) < 2:
        raise BagError(f'{path}: fewer than two /odom or /reference messages')
    t_odom = odom.get('stamp', odom['t'])
    t_ref = ref.get('stamp', ref['t'])
    origin = float(t_odom[0]) if t_odom[0] > WALL_CLOCK_S else 0.0
    order = np.argsort(t_odom, kind='stable')
    # A lockstep plant re-sends a state it has no torques for yet: keep one per stamp.
    order = order[np.r_[True, np.diff(t_odom[order]) > 0]]
    t = t_odom[order] - origin
    x, y, yaw = odom['x'][order], odom['y'][order], odom['yaw'][order]
    if _same_times(t_ref, t_odom[order]):
        x_r, y_r, th_r = ref['x'], ref['y'], ref['yaw']
        v_r, w_r = ref['v'], ref['omega']
    else:
        ro = np.argsort(t_ref, kind='stable')
        tr = t_ref[ro] - origin
        x_r, y_r = np.interp(t, tr, ref['x'][ro]), np.interp(t, tr, ref['y'][ro])
        th_r = _interp_angle(t, tr, ref['yaw'][ro])
        v_r, w_r = np.interp(t, tr, ref['v'][ro]), np.interp(t, tr, ref['omega'][ro])
    x_e, y_e, th_e = error_posture(x, y, yaw, x_r, y_r, th_r, ARRAY)
    series: dict[str, np.ndarray] = {
        't': t, 'x': x, 'y': y, 'theta': yaw, 'v': odom['v'][order],
        'omega': odom['omega'][order], 'x_r': x_r, 'y_r': y_r, 'theta_r': th_r, 'v_r': v_r,
        'omega_r': w_r, 'x_e': x_e, 'y_e': y_e, 'theta_e': th_e}
    extra: dict[str, dict[str, np.ndarray]] = {}
    if tp.GROUND_TRUTH in arrays and len(arrays[tp.GROUND_TRUTH]['t']):
        gt = arrays[tp.GROUND_TRUTH]
        tg = gt.get('stamp', gt['t'])
        go = np.argsort(tg, kind='stable')
        go = go[np.r_[True, np.diff(tg[go]) > 0]]   # one per stamp (lockstep re-sends)
        series['x_true'], series['y_true'], series['theta_true'] = _on_time_base(
            t, tg[go] - origin, np.column_stack([gt['x'][go], gt['y'][go], gt['yaw'][go]]))
    if tp.WHEEL_TORQUES in arrays:
        tq = arrays[tp.WHEEL_TORQUES]
        data = tq.get('data')
        if data is not None and data.ndim == 2 and data.shape[1] >= 2 and len(data):
            series['tau_r'], series['tau_l'] = _on_time_base(
                t, tq['t'] - (origin if tq['t'][0] > WALL_CLOCK_S else 0.0), data[:, :2])
    if tp.CMD_VEL in arrays and len(arrays[tp.CMD_VEL]['t']):
        cmd = arrays[tp.CMD_VEL]
        tc = cmd.get('stamp', cmd['t'])
        extra['cmd_vel'] = {'t': tc - origin, 'v_c': cmd['v'], 'omega_c': cmd['omega']}
        if _same_times(tc, t_odom[order]):
            series['v_c'], series['omega_c'] = cmd['v'], cmd['omega']
        else:
            # A realtime controller stamps its command with its own clock, after the /odom
            # it answers: the metrics take the command in force at each odometry time.
            series['v_c'], series['omega_c'] = _held(
                t, tc - origin, np.column_stack([cmd['v'], cmd['omega']]))
    for topic, key in ((tp.KINEMATIC_STATE, 'kinematic'), (tp.DYNAMIC_STATE, 'dynamic'),
                       (tp.DISTURBANCE, 'disturbance')):
        if topic in arrays and arrays[topic].get('data') is not None:
            cols = tp.columns(arrays[topic]['data'], arrays[topic].get('labels', []))
            ts = arrays[topic]['t']
            cols['t'] = ts - origin if len(ts) and ts[0] > WALL_CLOCK_S else ts
            extra[key] = cols
    return Run(path.name, series, extra, config, present, route)


VELOCITY_LOG_TOPICS = (tp.ODOM, tp.CMD_VEL)


def load_velocity_log(path: str | os.PathLike, tolerant: bool = False,
                      remap: Mapping[str, str] | None = None) -> tuple[Any, Config | None]:
    """
    Read a bag's ``/odom`` and ``/cmd_vel``: a ``VelocityLog`` and the recorded Config (or None).

    The log is a :class:`~fsmc_ros.core.identify.VelocityLog`.
    The time base and the one-per-stamp rule are those of :func:`load_run`; the commands are
    held at each odometry time (the latest at or before it, zero before the first). A bag
    without one of the two topics (after ``remap``) raises ``BagError`` naming those it has.
    When the bag records its run configuration, the window of its velocity disturbance
    (dv, d_omega: not in the base model) is marked excluded.
    """
    from fsmc_ros.core.identify import VelocityLog
    path = Path(path)
    names = {topic: dict(remap or {}).get(topic, topic) for topic in VELOCITY_LOG_TOPICS}
    with BagReader(path, tolerant=tolerant) as reader:
        missing = [names[t] + (f' (for {t})' if names[t] != t else '')
                   for t in VELOCITY_LOG_TOPICS if names[t] not in reader.topics]
        if missing:
            have = ', '.join(sorted(reader.topics)) or 'none'
            raise BagError(f'{path}: no {" or ".join(missing)} topic; identification needs '
                           f'{" and ".join(VELOCITY_LOG_TOPICS)} (use --remap FROM:=TO); '
                           f'the bag has: {have}')
        for topic in VELOCITY_LOG_TOPICS:
            info = reader.topics[names[topic]]
            if _normal(info.type) not in TYPES[topic]:
                raise BagError(f'{path}: {names[topic]} is {info.type}, identification needs '
                               f'{" or ".join(TYPES[topic])}')
        config = bag_config(reader)
        topics = tuple(sorted(reader.topics))
        raw = read_arrays(reader, [names[t] for t in VELOCITY_LOG_TOPICS])
    odom, cmd = raw[names[tp.ODOM]], raw[names[tp.CMD_VEL]]
    if len(odom['t']) < 2 or len(cmd['t']) < 1:
        raise BagError(f'{path}: fewer than two {names[tp.ODOM]} or no {names[tp.CMD_VEL]} '
                       'messages')
    t_odom = odom.get('stamp', odom['t'])
    order = np.argsort(t_odom, kind='stable')
    order = order[np.r_[True, np.diff(t_odom[order]) > 0]]
    t_abs = t_odom[order]
    tc = cmd.get('stamp', cmd['t'])
    if len(tc) and tc[0] <= WALL_CLOCK_S < t_abs[0]:
        tc = cmd['t']  # unstamped Twist: its log time
    co = np.argsort(tc, kind='stable')
    idx = np.searchsorted(tc[co], t_abs + SAME_TIME_S, side='right') - 1
    held = idx >= 0
    pick = co[np.clip(idx, 0, len(co) - 1)]
    v_cmd = np.where(held, cmd['v'][pick], 0.0)
    w_cmd = np.where(held, cmd['omega'][pick], 0.0)
    t = t_abs - t_abs[0]
    exclude = None
    if config is not None:
        d = config.disturbance
        start, end = d.window(d.KINEMATIC)
        if end > start and (d.dv.amplitude != 0.0 or d.domega.amplitude != 0.0):
            exclude = (t_abs >= start) & (t_abs <= end + 1e-9)
    return VelocityLog(path.name, t, v_cmd, w_cmd, odom['v'][order], odom['omega'][order],
                       odom['x'][order], odom['y'][order], odom['yaw'][order], exclude,
                       topics), config
