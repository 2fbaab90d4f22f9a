"""
The plan of a graph run: which nodes, their parameter file, the connections to wait for.

The constants here are the timing contract of ``fsmc bringup`` (how long a node gets to
exit, how long a lockstep run may be quiet before it has stalled).
"""

from __future__ import annotations

import json
import os
import random
from pathlib import Path
from typing import Any

from fsmc_ros import topics as tp
from fsmc_ros.core.config import render_yaml
from fsmc_ros.core.params import Config

# the torque graph (plant.model: torque); graph_nodes(config) gives the graph of a config
NODES = ('trajectory_generator', 'kinematic_controller', 'dynamic_controller',
         'simulated_plant')
# a velocity-controlled base takes /cmd_vel itself: no dynamic controller
VELOCITY_NODES = ('trajectory_generator', 'kinematic_controller', 'simulated_plant')
SIGINT_TIMEOUT = 5.0    # [s] wall time a node gets to exit after SIGINT
SIGTERM_TIMEOUT = 3.0   # [s] then after SIGTERM, before SIGKILL
RECORDER_SIGINT_TIMEOUT = 30.0  # [s] the recorder finishes the bag (summary, indexes) first
# topics on which the lockstep graph publishes at least one message per step t_0 .. t_n
PER_STEP_TOPICS = (tp.CLOCK, tp.ODOM, tp.JOINT_STATES, tp.DISTURBANCE, tp.REFERENCE,
                   tp.CMD_VEL, tp.WHEEL_TORQUES, tp.KINEMATIC_STATE,
                   tp.DYNAMIC_STATE)
VELOCITY_PER_STEP_TOPICS = (tp.CLOCK, tp.ODOM, tp.GROUND_TRUTH, tp.JOINT_STATES,
                            tp.DISTURBANCE, tp.REFERENCE, tp.CMD_VEL, tp.KINEMATIC_STATE)
REALTIME_LEAD = 0.5     # [s] between "connected" and t = 0 of a realtime run
# [s] between "connected" (as this process sees the graph) and the start of a lockstep run:
# a publisher matches a subscription it has discovered a little later, and t_0 sent before
# would only reach that reader in a re-send (a duplicate t_0 in a recorded bag)
LOCKSTEP_SETTLE = 0.5
# [s] lockstep re-send period of the plant under bringup: the graph is reliable and matched,
# so a re-send only answers a slow step (a loaded machine), never a lost message; each one
# is a duplicate state in a recorded bag
LOCKSTEP_RETRY = 2.0
# [s] wall time without a new controller state after which a lockstep run has stalled (the
# plant re-sends every LOCKSTEP_RETRY, so a live graph is never this quiet)
LOCKSTEP_STALL = 30.0
COLLECTOR_DEPTH = 10_000  # reader queue of the collector's per-step subscriptions [messages]


class GraphError(RuntimeError):
    """A node died, never connected, or the run did not finish; the message names it."""


def graph_model(config: Config | None) -> str:
    """
    Return the graph of a run: 'velocity' (no dynamic controller), 'torque' or 'torque_truth'.

    ``plant.model`` velocity, and mujoco on velocity servos (``plant.actuation``), run the
    velocity base's graph; torque the paper's (also without a config); mujoco on motors the
    paper's with the plant's ``~/ground_truth`` collected ('torque_truth').
    """
    if config is None:
        return 'torque'
    if config.plant.commands_velocity:
        return 'velocity'
    return 'torque_truth' if config.plant.has_truth else 'torque'


def graph_nodes(config: Config | None = None) -> tuple[str, ...]:
    """Return the nodes of the graph of ``config``: no dynamic controller on a velocity base."""
    return VELOCITY_NODES if graph_model(config) == 'velocity' else NODES


def per_step_topics(config: Config | None = None) -> tuple[str, ...]:
    """Return the topics with one message per lockstep step t_0 .. t_n for ``config``."""
    return VELOCITY_PER_STEP_TOPICS if graph_model(config) == 'velocity' else PER_STEP_TOPICS


def graph_topic(topic: str, namespace: str = '/') -> str:
    """
    Return a graph topic of :mod:`fsmc_ros.topics` as the nodes in ``namespace`` see it.

    Relative names move into the namespace; /clock too, since :func:`node_arguments` remaps
    it there (two lockstep graphs in one domain each need their own clock); /diagnostics
    stays shared.
    """
    if topic == tp.DIAGNOSTICS:
        return topic
    return tp.resolve(tp.relative(topic), namespace)


def node_arguments(namespace: str = '/') -> list[str]:
    """ROS arguments that put a node process in ``namespace`` (none for the root)."""
    ns = '/' + namespace.strip('/')
    if ns == '/':
        return []
    return ['-r', f'__ns:={ns}', '-r', f'{tp.CLOCK}:={graph_topic(tp.CLOCK, ns)}']


def _node_section(name: str, params: dict[str, Any]) -> str:
    lines = [f'{name}:', '  ros__parameters:']
    for key, value in params.items():
        if isinstance(value, bool):
            text = 'true' if value else 'false'
        elif isinstance(value, str):
            text = json.dumps(value)
        else:
            text = repr(value)
        lines.append(f'    {key}: {text}')
    return '\n'.join(lines) + '\n'


def graph_params_file(config: Config, mode: str, directory: Path,
                      node_params: dict[str, dict[str, Any]] | None = None,
                      record: bool = False, namespace: str = '/') -> Path:
    """
    Write the ROS 2 params file of a run: the config for all nodes, then per-node values.

    Node sections are keyed by the fully qualified node name (in ``namespace``).
    """
    nodes = graph_nodes(config)
    velocity = graph_model(config) == 'velocity'
    sections = {name: {'mode': mode} for name in nodes}
    sections['simulated_plant']['start_time'] = -1.0
    if mode == 'lockstep':
        for name in nodes:
            if name != 'simulated_plant':
                sections[name]['use_sim_time'] = True
        # the lockstep handshake needs the stamp t_k on /cmd_vel
        for name in ('kinematic_controller', 'dynamic_controller') + (
                ('simulated_plant',) if velocity else ()):
            if name in sections:
                sections[name]['use_stamped_cmd_vel'] = True
        sections['simulated_plant']['lockstep_retry_period'] = LOCKSTEP_RETRY
        # the plant's own start condition: /odom, /clock and the state topics matched as
        # bringup expects
        need = expected_subscribers(mode, record, graph_model(config))
        sections['simulated_plant']['start_subscribers'] = need[('simulated_plant', tp.ODOM)]
        sections['simulated_plant']['start_clock_subscribers'] = need.get(
            ('simulated_plant', tp.CLOCK), 0)
        sections['simulated_plant']['start_state_subscribers'] = need.get(
            ('simulated_plant', tp.JOINT_STATES), 0)
        if ('simulated_plant', tp.GROUND_TRUTH) in need:
            sections['simulated_plant']['start_truth_subscribers'] = need[
                ('simulated_plant', tp.GROUND_TRUTH)]
    else:
        sections['trajectory_generator']['start_time'] = -1.0
    for name, extra in (node_params or {}).items():
        sections.setdefault(name, {}).update(extra)
    text = render_yaml(config, 'fsmc bringup run parameters')
    ns = '/' + namespace.strip('/')
    if record and ns != '/':
        sections.setdefault('recorder', {})['topics'] = [
            graph_topic(t, ns) for t in tp.RECORDED]
    text += ''.join(_node_section(tp.resolve(n, ns), p) for n, p in sections.items())
    path = directory / 'run.yaml'
    path.write_text(text, encoding='utf-8')
    return path


def expected_subscribers(mode: str, record: bool,
                         model: str = 'torque') -> dict[tuple[str, str], int]:
    """Subscriptions each publisher of the graph must have matched before t_0, by (node, topic)."""
    extra = 1 if record else 0
    if model == 'velocity':
        return _velocity_expected_subscribers(mode, record)
    need = {('trajectory_generator', tp.REFERENCE): 1 + extra,     # kinematic controller
            ('kinematic_controller', tp.CMD_VEL): 1 + extra,        # dynamic controller
            ('kinematic_controller', tp.KINEMATIC_STATE): 1 + extra,  # bringup
            ('dynamic_controller', tp.WHEEL_TORQUES): 1 + extra,     # plant
            ('dynamic_controller', tp.DYNAMIC_STATE): 1 + extra,      # bringup
            ('simulated_plant', tp.ODOM): 3 + extra}                 # controllers, bringup
    if mode == 'lockstep':
        # the generator's ticks; the generator and the controllers take their sim time from
        # /odom (FsmcNode.time_from_odom): /clock only for the recorder (a recorded topic and
        # its sim time)
        need[('simulated_plant', tp.ODOM)] += 1
        if record:
            need[('simulated_plant', tp.CLOCK)] = 2
    if record:
        need[('simulated_plant', tp.JOINT_STATES)] = 1
        need[('simulated_plant', tp.DISTURBANCE)] = 1
    if model == 'torque_truth':
        need[('simulated_plant', tp.GROUND_TRUTH)] = 1 + extra   # bringup
    return need


def lockstep_deliveries(config: Config) -> int:
    """
    Reader deliveries per lockstep step of the graph of ``config`` (no recorder).

    Every publisher of :func:`expected_subscribers` sends once per step (the generator one
    reference, the one ahead), each to its expected readers, bringup's collector included.
    """
    return sum(expected_subscribers('lockstep', False, graph_model(config)).values())


def _velocity_expected_subscribers(mode: str, record: bool) -> dict[tuple[str, str], int]:
    """Return the expectations of the velocity base graph (generator, kinematic, plant)."""
    extra = 1 if record else 0
    need = {('trajectory_generator', tp.REFERENCE): 1 + extra,     # kinematic controller
            ('kinematic_controller', tp.CMD_VEL): 1 + extra,        # plant
            ('kinematic_controller', tp.KINEMATIC_STATE): 1 + extra,  # bringup
            ('simulated_plant', tp.ODOM): 2 + extra,                 # controller, bringup
            ('simulated_plant', tp.GROUND_TRUTH): 1 + extra}         # bringup
    if mode == 'lockstep':
        # as for the torque robot: the generator's ticks on /odom, /clock for the recorder
        need[('simulated_plant', tp.ODOM)] += 1
        if record:
            need[('simulated_plant', tp.CLOCK)] = 2
    if record:
        need[('simulated_plant', tp.JOINT_STATES)] = 1
        need[('simulated_plant', tp.DISTURBANCE)] = 1
    return need


def pick_domain_id() -> int:
    """Return ROS_DOMAIN_ID from the environment, or a random one in [1, 100]."""
    value = os.environ.get('ROS_DOMAIN_ID')
    if value:
        return int(value)
    return random.SystemRandom().randint(1, 100)
