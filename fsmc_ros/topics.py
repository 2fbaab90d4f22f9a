"""
Topic names, message types and the field order of the labelled arrays of the graph.

No ROS imports: the offline simulation bag writer, the analysis and the nodes share these.
A labelled ``std_msgs/Float64MultiArray`` carries one ``MultiArrayDimension`` whose label is
the comma-separated field names (size = stride = number of fields), optionally followed by
``@<stamp in s>`` (the nodes add the stamp of the state the values answer); readers also
accept one dimension per field, each labelled with its name.
"""

from collections.abc import Sequence

import numpy as np

NS_PER_S = 1_000_000_000

# The graph's topics as they resolve without a namespace (and appear in a bag). The nodes
# create them with relative(name) ('odom', 'cmd_vel', ...), so that a namespace or a remap
# moves the whole graph; /diagnostics and /clock stay absolute, as in every ROS 2 graph (a
# namespaced lockstep graph remaps /clock into its namespace: see fsmc_ros.graph.plan).
REFERENCE = '/reference'
REFERENCE_PATH = '/reference_path'
PLAN = '/plan'            # a route to follow (nav_msgs/Path), e.g. from Nav2's planner
GOAL = '/goal'            # the goal of the route followed (geometry_msgs/PoseStamped, latched)
WAYPOINTS = '/route_waypoints'  # the waypoints of that route (nav_msgs/Path, latched)
ODOM = '/odom'
CMD_VEL = '/cmd_vel'
WHEEL_TORQUES = '/wheel_torques'
JOINT_STATES = '/joint_states'
DISTURBANCE = '/disturbance'
KINEMATIC_STATE = '/kinematic_controller/state'
# The velocity base's true pose (its /odom is integrated from the encoders and drifts).
GROUND_TRUTH = '/simulated_plant/ground_truth'
DYNAMIC_STATE = '/dynamic_controller/state'
DIAGNOSTICS = '/diagnostics'
CLOCK = '/clock'
RECORDER_COUNTS = '/recorder/counts'
# The live view's outputs (nodes/live_view.py): RViz markers, and its Foxglove-only channels
LIVE_VIEW_MARKERS = '/live_view/markers'      # visualization_msgs/MarkerArray
LIVE_VIEW_SCENE = '/live_view/scene'          # foxglove.SceneUpdate (WebSocket only)
LIVE_VIEW_TRANSFORM = '/live_view/transform'  # foxglove.FrameTransform odom -> base_link
LIVE_VIEW_LIMITS = '/live_view/limits'        # JSON: the command limits, for the plots

# What the recorder records by default: every topic of the graph.
RECORDED: tuple[str, ...] = (REFERENCE, REFERENCE_PATH, ODOM, CMD_VEL, WHEEL_TORQUES, JOINT_STATES,
                             DISTURBANCE, KINEMATIC_STATE, DYNAMIC_STATE, GROUND_TRUTH,
                             DIAGNOSTICS, CLOCK, GOAL, WAYPOINTS)

TYPES: dict[str, str] = {
    REFERENCE: 'nav_msgs/msg/Odometry',
    REFERENCE_PATH: 'nav_msgs/msg/Path',
    PLAN: 'nav_msgs/msg/Path',
    GOAL: 'geometry_msgs/msg/PoseStamped',
    WAYPOINTS: 'nav_msgs/msg/Path',
    ODOM: 'nav_msgs/msg/Odometry',
    CMD_VEL: 'geometry_msgs/msg/TwistStamped',
    WHEEL_TORQUES: 'std_msgs/msg/Float64MultiArray',
    JOINT_STATES: 'sensor_msgs/msg/JointState',
    DISTURBANCE: 'std_msgs/msg/Float64MultiArray',
    KINEMATIC_STATE: 'std_msgs/msg/Float64MultiArray',
    GROUND_TRUTH: 'geometry_msgs/msg/PoseStamped',
    DYNAMIC_STATE: 'std_msgs/msg/Float64MultiArray',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    CLOCK: 'rosgraph_msgs/msg/Clock',
}

KINEMATIC_STATE_FIELDS = ('x_e', 'y_e', 'theta_e', 's1', 's2', 's2_dot', 'g', 'g_hat', 'v_c',
                          'omega_c', 'd_v_hat', 'd_omega_hat', 'psi_hat')
DYNAMIC_STATE_FIELDS = ('s3', 's4', 'v_c_dot', 'omega_c_dot', 'tau_r', 'tau_l')
DISTURBANCE_FIELDS = ('dv', 'domega', 'r_v', 'r_omega')
TORQUE_FIELDS = ('tau_r', 'tau_l')
WHEEL_JOINTS = ('right_wheel_joint', 'left_wheel_joint')


def relative(name: str) -> str:
    """Return the relative form of a topic name (``/odom`` -> ``odom``)."""
    return name.lstrip('/')


def resolve(name: str, namespace: str = '/') -> str:
    """Return the fully qualified name of ``name`` in ``namespace`` (absolute: unchanged)."""
    if name.startswith('/'):
        return name
    ns = '/' + namespace.strip('/')
    return (ns.rstrip('/') + '/' + name) if ns != '/' else '/' + name


def format_label(fields: Sequence[str], stamp_ns: int | None = None) -> str:
    """Label of a labelled array: field names, and ``@sec.nanosec`` when stamped."""
    names = ','.join(fields)
    if stamp_ns is None:
        return names
    sec, nsec = divmod(int(stamp_ns), NS_PER_S)
    return f'{names}@{sec}.{nsec:09d}'


def parse_label(label: str) -> tuple[tuple[str, ...], int | None]:
    """Field names and stamp [ns] (None if absent or malformed) of a label."""
    names, sep, stamp = label.partition('@')
    fields = tuple(names.split(',')) if names else ()
    if not sep:
        return fields, None
    sec, dot, nsec = stamp.partition('.')
    try:
        return fields, int(sec) * NS_PER_S + (int(nsec.ljust(9, '0')[:9]) if dot else 0)
    except ValueError:
        return fields, None


def layout_dims(fields: Sequence[str]) -> list[dict[str, object]]:
    """Return the ``MultiArrayLayout.dim`` entries that label ``fields``."""
    return [{'label': ','.join(fields), 'size': len(fields), 'stride': len(fields)}]


def field_names(labels: Sequence[str], width: int) -> tuple[str, ...]:
    """Return the field names of a labelled array (either labelling convention)."""
    labels = [str(x).split('@', 1)[0] for x in labels]
    if len(labels) == 1 and ',' in labels[0]:
        names = tuple(labels[0].split(','))
    else:
        names = tuple(labels)
    if len(names) != width:
        return tuple(f'f{i}' for i in range(width))
    return names


def columns(data: np.ndarray, labels: Sequence[str]) -> dict[str, np.ndarray]:
    """Split an (N, width) array of a labelled topic into named columns."""
    data = np.asarray(data, dtype=float)
    if data.ndim != 2:
        return {}
    return {name: data[:, i] for i, name in enumerate(field_names(labels, data.shape[1]))}
