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
        enc = cdr.encode
        for k in range(n):
            ns = int(round(d['t'][k] * 1e9))

            def put(topic: str, msg: dict[str, Any]) -> None:
                bag.write(topic, enc(tp.TYPES[topic], msg), ns, ns)

            put(tp.CLOCK, {'clock': _stamp(ns)})
            put(tp.ODOM, _odometry(ns, d['x'][k], d['y'][k], d['theta'][k], d['v'][k],
                                   d['omega'][k]))
            put(tp.REFERENCE, _odometry(ns, d['x_r'][k], d['y_r'][k], d['theta_r'][k],
                                        d['v_r'][k], d['omega_r'][k]))
            put(tp.CMD_VEL, {'header': {'stamp': _stamp(ns), 'frame_id': 'base_link'},
                             'twist': {'linear': {'x': d['v_c'][k], 'y': 0.0, 'z': 0.0},
                                       'angular': {'x': 0.0, 'y': 0.0,
                                                   'z': d['omega_c'][k]}}})
            if not velocity:
                put(tp.WHEEL_TORQUES, _array(tp.TORQUE_FIELDS, (d['tau_r'][k],
                                                                d['tau_l'][k])))
            else:
                yaw = d['theta_true'][k]
                put(tp.GROUND_TRUTH, {
                    'header': {'stamp': _stamp(ns), 'frame_id': 'odom'},
                    'pose': {'position': {'x': d['x_true'][k], 'y': d['y_true'][k], 'z': 0.0},
                             'orientation': {'x': 0.0, 'y': 0.0, 'z': math.sin(0.5 * yaw),
                                             'w': math.cos(0.5 * yaw)}}})
            w_r = (d['v'][k] + robot.half_track * d['omega'][k]) / robot.wheel_radius
            w_l = (d['v'][k] - robot.half_track * d['omega'][k]) / robot.wheel_radius
            put(tp.JOINT_STATES, {'header': {'stamp': _stamp(ns), 'frame_id': 'base_link'},
                                  'name': list(tp.WHEEL_JOINTS),
                                  'position': [d['phi_r'][k], d['phi_l'][k]],
                                  'velocity': [w_r, w_l],
                                  'effort': [] if velocity else [d['tau_r'][k],
                                                                 d['tau_l'][k]]})
            put(tp.DISTURBANCE, _array(tp.DISTURBANCE_FIELDS,
                                       [d[f][k] for f in tp.DISTURBANCE_FIELDS]))
            put(tp.KINEMATIC_STATE, _array(tp.KINEMATIC_STATE_FIELDS,
                                           [d[f][k] for f in tp.KINEMATIC_STATE_FIELDS]))
            if not velocity:
                put(tp.DYNAMIC_STATE, _array(tp.DYNAMIC_STATE_FIELDS,
                                             [d[f][k] for f in tp.DYNAMIC_STATE_FIELDS]))
            count += len(topics)
    return count


def write_velocity_log(log: Any, config: Any, path: str | os.PathLike) -> int:
    """
    Write a :class:`~fsmc_ros.core.identify.VelocityLog` as ``/odom`` and ``/cmd_vel``.

    What a robot's identification log holds (``fsmc sim --excite``), in sim time, with the
    Config as the ``fsmc_ros`` Metadata record; return the message count.
    """
    count = 0
    with BagWriter(path) as bag:
        bag.add_metadata(RECORD, config_record(config))
        for name in (tp.ODOM, tp.CMD_VEL, tp.CLOCK):
            bag.add_topic(name, tp.TYPES[name], [default_qos()])
        for k in range(len(log.t)):
            ns = int(round(float(log.t[k]) * 1e9))
            bag.write(tp.CLOCK, cdr.encode(tp.TYPES[tp.CLOCK], {'clock': _stamp(ns)}), ns, ns)
            bag.write(tp.ODOM, cdr.encode(tp.TYPES[tp.ODOM], _odometry(
                ns, float(log.x[k]), float(log.y[k]), float(log.theta[k]), float(log.v[k]),
                float(log.omega[k]))), ns, ns)
            cmd = {'header': {'stamp': _stamp(ns), 'frame_id': 'base_link'},
                   'twist': {'linear': {'x': float(log.v_cmd[k]), 'y': 0.0, 'z': 0.0},
                             'angular': {'x': 0.0, 'y': 0.0, 'z': float(log.omega_cmd[k])}}}
            bag.write(tp.CMD_VEL, cdr.encode(tp.TYPES[tp.CMD_VEL], cmd), ns, ns)
            count += 3
    return count
