"""
Write an offline simulation as a bag with the graph's topics and types.

``fsmc sim --out`` and the node graph produce the same topics, so every analysis reads one
kind of file. Times are sim time: log time = publish time = header stamp = t_k.

A velocity base (``plant.model: velocity``) has the topics of its graph: no
``/wheel_torques`` and no ``/dynamic_controller/state`` (its driver closes the wheel loops;
``/joint_states`` carries no effort), and ``/simulated_plant/ground_truth`` with the true
pose beside the encoder odometry on ``/odom``. The run's
Config goes in as the ``fsmc_ros`` Metadata record (see ``runconfig``).
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from fsmc_ros import topics as tp
from fsmc_ros.bag import cdr
from fsmc_ros.bag.runconfig import config_record, RECORD
from fsmc_ros.bag.writer import BagWriter, default_qos

SIM_TOPICS = (tp.REFERENCE, tp.ODOM, tp.CMD_VEL, tp.WHEEL_TORQUES, tp.JOINT_STATES,
              tp.DISTURBANCE, tp.KINEMATIC_STATE, tp.DYNAMIC_STATE, tp.CLOCK)
VELOCITY_SIM_TOPICS = (tp.REFERENCE, tp.ODOM, tp.GROUND_TRUTH, tp.CMD_VEL, tp.JOINT_STATES,
                       tp.DISTURBANCE, tp.KINEMATIC_STATE, tp.CLOCK)


def _stamp(ns: int) -> dict[str, int]:
    return {'sec': ns // 1_000_000_000, 'nanosec': ns % 1_000_000_000}


def _odometry(ns: int, x: float, y: float, yaw: float, v: float, omega: float) -> dict[str, Any]:
    msg = cdr.zero_message(tp.TYPES[tp.ODOM])
    msg['header'] = {'stamp': _stamp(ns), 'frame_id': 'odom'}
    msg['child_frame_id'] = 'base_link'
    pose = msg['pose']['pose']
    pose['position'] = {'x': x, 'y': y, 'z': 0.0}
    pose['orientation'] = {'x': 0.0, 'y': 0.0, 'z': math.sin(0.5 * yaw),
                           'w': math.cos(0.5 * yaw)}
    msg['twist']['twist'] = {'linear': {'x': v, 'y': 0.0, 'z': 0.0},
                             'angular': {'x': 0.0, 'y': 0.0, 'z': omega}}
    return msg


def _array(fields: Any, values: Any) -> dict[str, Any]:
    return {'layout': {'dim': tp.layout_dims(fields), 'data_offset': 0},
            'data': [float(v) for v in values]}


def _path(points: Any, goal_yaw: Any = None) -> dict[str, Any]:
    """Build a nav_msgs/Path at t = 0 through the points (N, 2) [m], headed along the polyline."""
    poses = []
    n = len(points)
    for i in range(n):
        a, b = (points[i], points[i + 1]) if i + 1 < n else (points[i - 1], points[i])
        yaw = math.atan2(b[1] - a[1], b[0] - a[0]) if n > 1 else 0.0
        if i == n - 1 and goal_yaw is not None:
            yaw = goal_yaw
        poses.append(_pose(0, float(points[i][0]), float(points[i][1]), yaw))
    return {'header': {'stamp': _stamp(0), 'frame_id': 'odom'}, 'poses': poses}


def _pose(ns: int, x: float, y: float, yaw: Any) -> dict[str, Any]:
    """Build a geometry_msgs/PoseStamped; yaw None gives the all-zero quaternion (no heading)."""
    q = ({'x': 0.0, 'y': 0.0, 'z': 0.0, 'w': 0.0} if yaw is None else
         {'x': 0.0, 'y': 0.0, 'z': math.sin(0.5 * yaw), 'w': math.cos(0.5 * yaw)})
    return {'header': {'stamp': _stamp(ns), 'frame_id': 'odom'},
            'pose': {'position': {'x': x, 'y': y, 'z': 0.0}, 'orientation': q}}


def _write_route(bag: BagWriter, route: Any) -> int:
    """Write the route's latched topics at t = 0, as the trajectory generator publishes them."""
    latched = [default_qos(durability='transient_local')]
    messages = ((tp.REFERENCE_PATH, _path(route.polyline())),
                (tp.WAYPOINTS, _path(route.waypoints.xy, route.goal_yaw)),
                (tp.GOAL, _pose(int(round(route.duration * 1e9)), route.goal[0],
                                route.goal[1], route.goal_yaw)))
    for topic, msg in messages:
        bag.add_topic(topic, tp.TYPES[topic], latched)
        bag.write(topic, cdr.encode(tp.TYPES[topic], msg), 0, 0)
    return len(messages)


def write_sim_bag(result: Any, path: str | os.PathLike, route: Any = None) -> int:
    """
    Write a :class:`~fsmc_ros.core.simulation.SimResult` as a bag; return the count.

    With ``route`` (a :class:`~fsmc_ros.core.path.PathReference`) the bag also holds its
    latched ``reference_path``, ``route_waypoints`` and ``goal``, so that ``fsmc analyze``
    knows it is a path run.
    """
    d = result.data
    n = len(d['t'])
    robot = result.config.robot
    velocity = 'x_true' in d
    topics = VELOCITY_SIM_TOPICS if velocity else SIM_TOPICS
    count = 0
    with BagWriter(path) as bag:
        bag.add_metadata(RECORD, config_record(result.config))
        if route is not None:
            count += _write_route(bag, route)
        for name in topics:
            bag.add_topic(name, tp.TYPES[name], [default_qos()])
        encoders = _step_encoders(velocity)
        for lo in range(0, n, BLOCK_STEPS):
            block = range(lo, min(lo + BLOCK_STEPS, n))
            ns = [int(round(d['t'][k] * 1e9)) for k in block]
            streams = [(topic, encoders[topic].encode_rows(columns, len(ns)))
                       for topic, columns in _step_columns(d, block, ns, robot, velocity)]
            for i, stamp in enumerate(ns):
                for topic, rows in streams:
                    bag.write(topic, rows[i], stamp, stamp)
            count += len(ns) * len(topics)
    return count


# Steps encoded at once by write_sim_bag (bounds the memory of a long run's bytes).
BLOCK_STEPS = 10_000


def _step_encoders(velocity: bool) -> dict[str, cdr.RowEncoder]:
    """Return the per-step topics' row encoders (samples of every step's strings, lengths)."""
    samples = {tp.CLOCK: {'clock': _stamp(0)}, tp.ODOM: _odometry(0, 0.0, 0.0, 0.0, 0.0, 0.0),
               tp.REFERENCE: _odometry(0, 0.0, 0.0, 0.0, 0.0, 0.0),
               tp.CMD_VEL: {'header': {'stamp': _stamp(0), 'frame_id': 'base_link'}},
               tp.JOINT_STATES: {'header': {'stamp': _stamp(0), 'frame_id': 'base_link'},
                                 'name': list(tp.WHEEL_JOINTS), 'position': [0.0, 0.0],
                                 'velocity': [0.0, 0.0],
                                 'effort': [] if velocity else [0.0, 0.0]},
               tp.DISTURBANCE: _array(tp.DISTURBANCE_FIELDS, [0.0] * len(tp.DISTURBANCE_FIELDS)),
               tp.KINEMATIC_STATE: _array(tp.KINEMATIC_STATE_FIELDS,
                                          [0.0] * len(tp.KINEMATIC_STATE_FIELDS))}
    if velocity:
        samples[tp.GROUND_TRUTH] = _pose(0, 0.0, 0.0, 0.0)
    else:
        samples[tp.WHEEL_TORQUES] = _array(tp.TORQUE_FIELDS, (0.0, 0.0))
        samples[tp.DYNAMIC_STATE] = _array(tp.DYNAMIC_STATE_FIELDS,
                                           [0.0] * len(tp.DYNAMIC_STATE_FIELDS))
    return {topic: cdr.RowEncoder(tp.TYPES[topic], msg) for topic, msg in samples.items()}


def _step_columns(d: dict[str, Any], block: range, ns: list[int], robot: Any,
                  velocity: bool) -> list[tuple[str, dict[str, Any]]]:
    """
    Return each per-step topic's numeric fields over ``block``, in the order of a step.

    The values are those a message dict per step would hold (the same float operations,
    quaternions by math.sin and math.cos), so the bytes are those of cdr.encode.
    """
    k0, k1 = block.start, block.stop
    out = _log_columns(d, block, ns)
    out.insert(2, (tp.REFERENCE, _odometry_columns(d, block, ns, 'x_r', 'y_r', 'theta_r',
                                                   'v_r', 'omega_r')))
    header = _header_columns(ns)

    def col(name: str) -> Any:
        return d[name][k0:k1]

    def array(fields: Any) -> dict[str, Any]:
        return {'data': np.column_stack([col(f) for f in fields])}
    if not velocity:
        out.append((tp.WHEEL_TORQUES, array(('tau_r', 'tau_l'))))
    else:
        z, w = _quaternion_columns(col('theta_true'))
        out.append((tp.GROUND_TRUTH, {**header, 'pose.position.x': col('x_true'),
                                      'pose.position.y': col('y_true'),
                                      'pose.orientation.z': z, 'pose.orientation.w': w}))
    v, omega = col('v'), col('omega')
    joints = {**header, 'position': np.column_stack([col('phi_r'), col('phi_l')]),
              'velocity': np.column_stack([(v + robot.half_track * omega) / robot.wheel_radius,
                                           (v - robot.half_track * omega) / robot.wheel_radius])}
    if not velocity:
        joints['effort'] = np.column_stack([col('tau_r'), col('tau_l')])
    out += [(tp.JOINT_STATES, joints), (tp.DISTURBANCE, array(tp.DISTURBANCE_FIELDS)),
            (tp.KINEMATIC_STATE, array(tp.KINEMATIC_STATE_FIELDS))]
    if not velocity:
        out.append((tp.DYNAMIC_STATE, array(tp.DYNAMIC_STATE_FIELDS)))
    return out


def _quaternion_columns(yaw: Any) -> tuple[list[float], list[float]]:
    """Return the quaternions' z and w of the headings ``yaw`` (math.sin, math.cos of yaw/2)."""
    half = [0.5 * a for a in yaw]
    return [math.sin(a) for a in half], [math.cos(a) for a in half]


def _header_columns(ns: list[int]) -> dict[str, list[int]]:
    """Return the header stamps of the steps at ``ns`` [ns]."""
    return {'header.stamp.sec': [t // 1_000_000_000 for t in ns],
            'header.stamp.nanosec': [t % 1_000_000_000 for t in ns]}


def _odometry_columns(d: dict[str, Any], block: range, ns: list[int], x: str, y: str,
                      yaw: str, v: str, omega: str) -> dict[str, Any]:
    """Return an Odometry's numeric fields over ``block`` from the series named."""
    k0, k1 = block.start, block.stop
    z, w = _quaternion_columns(d[yaw][k0:k1])
    return {**_header_columns(ns), 'pose.pose.position.x': d[x][k0:k1],
            'pose.pose.position.y': d[y][k0:k1],
            'pose.pose.orientation.z': z, 'pose.pose.orientation.w': w,
            'twist.twist.linear.x': d[v][k0:k1], 'twist.twist.angular.z': d[omega][k0:k1]}


def _log_columns(d: dict[str, Any], block: range, ns: list[int]
                 ) -> list[tuple[str, dict[str, Any]]]:
    """Return /clock, /odom, /cmd_vel over ``block`` (x, y, theta, v, omega, v_c, omega_c)."""
    k0, k1 = block.start, block.stop
    header = _header_columns(ns)
    return [(tp.CLOCK, {'clock.sec': header['header.stamp.sec'],
                        'clock.nanosec': header['header.stamp.nanosec']}),
            (tp.ODOM, _odometry_columns(d, block, ns, 'x', 'y', 'theta', 'v', 'omega')),
            (tp.CMD_VEL, {**header, 'twist.linear.x': d['v_c'][k0:k1],
                          'twist.angular.z': d['omega_c'][k0:k1]})]


def write_velocity_log(log: Any, config: Any, path: str | os.PathLike) -> int:
    """
    Write a :class:`~fsmc_ros.core.identify.VelocityLog` as ``/odom`` and ``/cmd_vel``.

    What a robot's identification log holds (``fsmc sim --excite``), in sim time, with the
    Config as the ``fsmc_ros`` Metadata record; return the message count.
    """
    count = 0
    encoders = _step_encoders(False)
    series = {'x': log.x, 'y': log.y, 'theta': log.theta, 'v': log.v, 'omega': log.omega,
              'v_c': log.v_cmd, 'omega_c': log.omega_cmd}
    with BagWriter(path) as bag:
        bag.add_metadata(RECORD, config_record(config))
        for name in (tp.ODOM, tp.CMD_VEL, tp.CLOCK):
            bag.add_topic(name, tp.TYPES[name], [default_qos()])
        for lo in range(0, len(log.t), BLOCK_STEPS):
            block = range(lo, min(lo + BLOCK_STEPS, len(log.t)))
            ns = [int(round(float(log.t[k]) * 1e9)) for k in block]
            columns = dict(_log_columns(series, block, ns))
            streams = [(topic, encoders[topic].encode_rows(columns[topic], len(ns)))
                       for topic in (tp.CLOCK, tp.ODOM, tp.CMD_VEL)]
            for i, stamp in enumerate(ns):
                for topic, rows in streams:
                    bag.write(topic, rows[i], stamp, stamp)
            count += 3 * len(ns)
    return count
