"""
A robot of ``plant.model: mujoco`` as a compiled MuJoCo model (DESIGN.md section 7).

The MJCF (``plant.mjcf``, or a URDF MuJoCo compiles) holds the robot and the floor: a body
with a free joint (base_link) and hinge joints for the wheels (``plant.left_wheel_joints``,
``plant.right_wheel_joints``, one or more per side). The package edits it before compiling:

- the actuators: any the file has on the wheel joints are removed, and one per wheel joint
  is added: a motor (``plant.actuation: torque``, the dynamic controller's tau_R, tau_L,
  eq. 50-53: the side's torque split evenly over its joints) or an integrated-velocity
  servo (``velocity``: the set point w_sp [rad/s] is integrated into a position q_sp and the
  joint torque is kp (q_sp - q) - kv q', limited to +-servo_torque_max: a PI loop on the
  wheel speed, as a wheel's motor driver runs);
- the payload: the body named ``payload`` gets ``physics.payload_mass`` [kg] at
  ``physics.payload_offset`` [m] in base_link;
- the ground: ``physics.friction`` on the wheels' geoms and the world's (MuJoCo takes the
  larger of two touching geoms' friction; casters with a higher ``priority`` keep theirs),
  and a slope by tilting gravity by ``physics.slope`` [rad] towards
  ``physics.slope_direction`` [rad]: the odom frame lies in the slope plane;
- the step: ``physics.timestep`` [s].

Errors (a missing file, a joint that is not there, a payload without its body) are
:class:`~fsmc_ros.core.params.ConfigError` with one line naming the problem.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from pathlib import Path

import mujoco
import numpy as np

from fsmc_ros.core.config import find_config
from fsmc_ros.core.params import Config, ConfigError

GRAVITY = 9.81  # [m/s^2]
# The integrated-velocity servo's position reference: wide enough never to bind (a wheel at
# 100 rad/s for a day turns 8.6e6 rad).
SERVO_ACTRANGE = 1e8  # [rad]


def _engine_warning(text: str) -> None:
    """Print MuJoCo's warnings as one line; a blown-up state is the plant's to report."""
    if 'QACC' in text:   # MujocoPlant.unstable_at: the run reads NaN, its metrics 'diverged'
        return
    print(f'fsmc: warning: mujoco: {text.strip()}', file=sys.stderr)


mujoco.set_mju_user_warning(_engine_warning)


@dataclasses.dataclass
class PhysicsModel:
    """A compiled robot: the model, its indices, and what the plant needs to drive it."""

    model: mujoco.MjModel
    path: Path
    root_qpos: int             # address of base_link's free joint in qpos (x, y, z, quat)
    root_qvel: int             # address in qvel (v_x, v_y, v_z world; w body frame)
    root_body: int             # base_link's body id
    left_qpos: np.ndarray      # qpos addresses of the left wheel joints
    right_qpos: np.ndarray
    left_qvel: np.ndarray
    right_qvel: np.ndarray
    left_act: np.ndarray       # actuator ids of the left wheel joints (ctrl indices)
    right_act: np.ndarray
    height: float              # [m] base_link's height above the floor at rest (the file's)
    velocity: bool             # servo actuators (True) or motors


def resolve_mjcf(name: str) -> Path:
    """Return the path of ``plant.mjcf``: as given, or in the package's config directory."""
    try:
        return find_config(name)
    except ConfigError:
        raise ConfigError(f'plant.mjcf: file not found: {name}') from None


def _joint(spec: mujoco.MjSpec, name: str, path: Path) -> None:
    """Refuse a wheel joint name that the MJCF lacks or that is not a hinge."""
    joint = spec.joint(name)
    if joint is None:
        known = ', '.join(j.name for j in spec.joints if j.name) or 'none'
        raise ConfigError(f'{path.name}: no joint {name!r} (plant.*_wheel_joints); its '
                          f'joints: {known}')
    if joint.type != mujoco.mjtJoint.mjJNT_HINGE:
        raise ConfigError(f'{path.name}: wheel joint {name!r} is not a hinge')


def _load_spec(path: Path) -> mujoco.MjSpec:
    try:
        return mujoco.MjSpec.from_file(str(path))
    except (ValueError, RuntimeError, OSError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ConfigError(f'plant.mjcf {path}: MuJoCo cannot load it: {first}') from None


def build_model(config: Config) -> PhysicsModel:
    """Load, edit and compile the robot of ``config`` (see the module docstring)."""
    plant, phys = config.plant, config.physics
    path = resolve_mjcf(plant.mjcf)
    spec = _load_spec(path)
    wheels = tuple(plant.left_wheel_joints) + tuple(plant.right_wheel_joints)
    if len(set(wheels)) != len(wheels):
        raise ConfigError('plant.left_wheel_joints and right_wheel_joints: a joint is named '
                          'twice')
    for name in wheels:
        _joint(spec, name, path)
    roots = [j for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_FREE]
    if len(roots) != 1:
        raise ConfigError(f'{path.name}: expected one free joint (the base), found '
                          f'{len(roots)}')
    for act in list(spec.actuators):
        if act.target in wheels:
            spec.delete(act)
    velocity = plant.actuation == 'velocity'
    for name in wheels:
        act = spec.add_actuator()
        act.name = f'fsmc_{name}'
        act.target = name
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        if velocity:
            act.set_to_intvelocity(kp=phys.servo_kp, kv=phys.servo_kv)
            act.actlimited = True
            act.actrange = [-SERVO_ACTRANGE, SERVO_ACTRANGE]
            act.forcelimited = True
            act.forcerange = [-phys.servo_torque_max, phys.servo_torque_max]
        else:
            act.set_to_motor()
            if phys.motor_torque_max > 0.0:
                act.forcelimited = True
                act.forcerange = [-phys.motor_torque_max, phys.motor_torque_max]
    payload = spec.body('payload')
    if phys.payload_mass > 0.0:
        if payload is None:
            raise ConfigError(f'{path.name}: physics.payload_mass needs a body named '
                              "'payload' fixed to the base")
        payload.mass = phys.payload_mass
        payload.pos = list(phys.payload_offset)
        payload.ipos = [0.0, 0.0, 0.0]
        # a 0.2 m cube of that mass, about its centre [kg m^2]
        i = phys.payload_mass * 0.2 ** 2 / 6.0
        payload.inertia = [i, i, i]
        payload.explicitinertial = True
    spec.option.timestep = phys.timestep
    g = GRAVITY
    spec.option.gravity = [g * math.sin(phys.slope) * math.cos(phys.slope_direction),
                           g * math.sin(phys.slope) * math.sin(phys.slope_direction),
                           -g * math.cos(phys.slope)]
    try:
        model = spec.compile()
    except (ValueError, RuntimeError) as exc:
        raise ConfigError(f'plant.mjcf {path}: MuJoCo cannot compile it: '
                          f'{str(exc).strip().splitlines()[0]}') from None
    if phys.friction > 0.0:
        for g_id in range(model.ngeom):
            body = model.geom_bodyid[g_id]
            joint = model.body_jntadr[body]
            is_wheel = joint >= 0 and model.joint(joint).name in wheels
            if body == 0 or is_wheel:
                model.geom_friction[g_id, 0] = phys.friction
    root = model.joint(roots[0].name)

    def addresses(names: tuple[str, ...], table: np.ndarray) -> np.ndarray:
        return np.array([table[model.joint(n).id] for n in names], dtype=np.int64)

    def actuators(names: tuple[str, ...]) -> np.ndarray:
        return np.array([model.actuator(f'fsmc_{n}').id for n in names], dtype=np.int64)

    left, right = tuple(plant.left_wheel_joints), tuple(plant.right_wheel_joints)
    return PhysicsModel(
        model=model, path=path, root_qpos=int(model.jnt_qposadr[root.id]),
        root_qvel=int(model.jnt_dofadr[root.id]), root_body=int(model.jnt_bodyid[root.id]),
        left_qpos=addresses(left, model.jnt_qposadr),
        right_qpos=addresses(right, model.jnt_qposadr),
        left_qvel=addresses(left, model.jnt_dofadr),
        right_qvel=addresses(right, model.jnt_dofadr),
        left_act=actuators(left), right_act=actuators(right),
        height=float(model.qpos0[model.jnt_qposadr[root.id] + 2]), velocity=velocity)


def steps_per_control(config: Config) -> int:
    """Physics steps per control step: scenario.dt / physics.timestep, a whole number."""
    ratio = config.scenario.dt / config.physics.timestep
    n = int(round(ratio))
    if n < 1 or abs(ratio - n) > 1e-6 * n:
        raise ConfigError(f'scenario.dt = {config.scenario.dt:g} s is not a whole number of '
                          f'physics.timestep = {config.physics.timestep:g} s')
    return n
