"""
Typed, self-validating parameter sets for the controllers, the plant and a scenario.

Every field carries its description, unit and allowed range in its metadata, so that the
validation here, the ROS parameter descriptors of the nodes and the README tables all come
from one place. An invalid value raises ``ValueError`` naming the parameter, the value and
the allowed range.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any
from collections.abc import Iterator, Mapping

INF = math.inf
# Upper (and lower) bound of parameters that have no physical one: refuses extreme values
# such as 1e308 that overflow the arithmetic, while no sensible setting comes near it.
FINITE_MAX = 1e6
MAX_MESSAGE = 300  # characters of an error message (values can be long lists)
# The kinematic laws (core/laws.py, core/kinematic.py), by their parameter name.
LAWS: tuple[str, ...] = ('paper', 'coupled', 'kanayama', 'smc_sign', 'offset_ism')


def spec(default: Any, desc: str, unit: str = '', lo: float = -INF, hi: float = INF,
         lo_open: bool = False, hi_open: bool = False, allow_inf: bool = False,
         choices: tuple[str, ...] | None = None, integer: bool = False,
         auto: bool = False, text: bool = False) -> Any:
    """
    Declare a parameter field with its description, unit and allowed range.

    ``auto=True`` also accepts the string ``'auto'`` (the value is then chosen by the code);
    ``text=True`` declares a string (a list of strings when the default is a list).
    """
    if hi == INF and not allow_inf:
        hi = FINITE_MAX
    if lo == -INF:
        lo = -FINITE_MAX
    meta = dict(desc=desc, unit=unit, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open,
                allow_inf=allow_inf, choices=choices, integer=integer, auto=auto, text=text)
    if isinstance(default, (list, tuple)):
        return dataclasses.field(default_factory=lambda: tuple(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def range_text(meta: dict[str, Any]) -> str:
    """Human-readable allowed range of a field, e.g. ``(0, inf)`` or ``one of a, b``."""
    if meta['choices']:
        return 'one of ' + ', '.join(meta['choices'])
    if meta.get('text'):
        return 'text'
    lo_b = '(' if meta['lo_open'] else '['
    hi_b = ')' if meta['hi_open'] or (meta['hi'] == INF and not meta['allow_inf']) else ']'
    text = f"{lo_b}{meta['lo']:g}, {meta['hi']:g}{hi_b}"
    return f'auto or {text}' if meta.get('auto') else text


def _check_number(name: str, value: Any, meta: dict[str, Any]) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f'{name} = {value!r}: expected a number in {range_text(meta)}')
    if meta['integer'] and not float(value).is_integer():
        raise ValueError(f'{name} = {value!r}: expected an integer in {range_text(meta)}')
    x = float(value)
    if math.isnan(x) or (math.isinf(x) and not meta['allow_inf']):
        raise ValueError(f'{name} = {value!r}: expected a finite number in {range_text(meta)}')
    lo, hi = meta['lo'], meta['hi']
    if x < lo or x > hi or (meta['lo_open'] and x == lo) or (meta['hi_open'] and x == hi):
        raise ValueError(f'{name} = {value!r}: out of range, allowed {range_text(meta)}')
    return int(x) if meta['integer'] else x


def _check_text(name: str, value: Any, listed: bool) -> Any:
    """Return a text value (a tuple of non-empty strings for a list field) or raise."""
    if not listed:
        if not isinstance(value, str):
            raise ValueError(f'{name} = {value!r}: expected a text')
        return value
    if (not isinstance(value, (list, tuple)) or not value
            or not all(isinstance(v, str) and v for v in value)):
        raise ValueError(f'{name} = {value!r}: expected a list of one or more names')
    return tuple(value)


class Params:
    """Base of the parameter dataclasses: validates every field after construction."""

    def __post_init__(self) -> None:
        """Validate each field against its declared range, then the cross-field rules."""
        prefix = getattr(self, 'section', '') or getattr(self, 'SECTION', type(self).__name__)
        for f in dataclasses.fields(self):
            meta = f.metadata
            if not meta:
                continue
            name = f'{prefix}.{f.name}'
            value = getattr(self, f.name)
            if meta.get('auto') and value == 'auto':
                continue
            if meta['choices']:
                if value not in meta['choices']:
                    raise ValueError(f'{name} = {value!r}: expected {range_text(meta)}')
            elif meta.get('text'):
                listed = f.default is dataclasses.MISSING   # a tuple: a default_factory
                object.__setattr__(self, f.name, _check_text(name, value, listed))
            elif (isinstance(f.default, tuple) or f.default is dataclasses.MISSING
                  or (meta.get('auto') and f.name == 'initial_error'
                      and isinstance(value, (list, tuple)))):
                if not isinstance(value, (list, tuple)):
                    raise ValueError(f'{name} = {value!r}: expected a list of numbers')
                checked = tuple(_check_number(f'{name}[{i}]', v, meta)
                                for i, v in enumerate(value))
                object.__setattr__(self, f.name, checked)
            else:
                object.__setattr__(self, f.name, _check_number(name, value, meta))
        self.validate()

    def validate(self) -> None:
        """Cross-field rules; overridden where a parameter set has them."""

    @classmethod
    def field_specs(cls) -> Iterator[tuple[str, Any, dict[str, Any]]]:
        """Yield (name, default, metadata) of every declared field."""
        for f in dataclasses.fields(cls):
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            yield f.name, default, dict(f.metadata)


@dataclasses.dataclass(frozen=True)
class RobotParams(Params):
    """Nominal robot model, eq. (1), (2) and (6): what the controllers believe."""

    SECTION = 'robot'
    mass: float = spec(4.0, 'robot mass m', 'kg', 0.0, lo_open=True)
    inertia: float = spec(3.0, 'moment of inertia I about the vertical axis', 'kg*m^2', 0.0,
                          lo_open=True)
    wheel_radius: float = spec(0.03, 'wheel radius R_a', 'm', 0.0, lo_open=True)
    half_track: float = spec(0.15, 'half the distance between the wheels, L', 'm', 0.0,
                             lo_open=True)


@dataclasses.dataclass(frozen=True)
class KinematicParams(Params):
    """Gains of the kinematic controller: GFTSM, eq. (15)-(18), and fuzzy ERL, eq. (25)-(36)."""

    SECTION = 'kinematic'
    law: str = spec('paper', 'kinematic law', choices=LAWS)
    p: float = spec(10.0, 'denominator p of the terminal power q/p (p > q)', '', 0.0,
                    lo_open=True)
    q: float = spec(9.0, 'numerator q of the terminal power q/p (q < p)', '', 0.0, lo_open=True)
    alpha: float = spec(50.0, 'GFTSM linear gain alpha', '1/s', 0.0, lo_open=True)
    beta: float = spec(50.0, 'GFTSM terminal gain beta', 'rad^(1-q/p)/s', 0.0, lo_open=True)
    k: float = spec(30.0, 'exponential reaching gain k of the linear law', '1/s', 0.0,
                    lo_open=True)
    k1: float = spec(250.0, 'adaptation gain k1 of G_hat, eq. (35)', '1/s', 0.0)
    delta: float = spec(0.08, 'boundary layer delta of s2/(|s2|+delta)', 'm', 0.0, lo_open=True)
    g_hat_max: float = spec(2.0, 'upper clamp of the switching gain G_hat', 'm/s', 0.0)
    g_hat_init: float = spec(0.0, 'initial switching gain G_hat(0)', 'm/s', 0.0)
    k_x: float = spec(10.0, 'kanayama: longitudinal gain K_x', '1/s', 0.0, lo_open=True)
    k_y: float = spec(25.0, 'kanayama: lateral gain K_y', '1/m^2', 0.0, lo_open=True)
    k_theta: float = spec(10.0, 'kanayama: heading gain K_theta', '1/m', 0.0, lo_open=True)
    smc_gain_v: float = spec(1.5, 'smc_sign: switching gain on v', 'm/s', 0.0)
    smc_gain_omega: float = spec(2.5, 'smc_sign: switching gain on omega', 'rad/s', 0.0)
    k_phi: float = spec(4.0, 'coupled, smc_sign: lateral gain of the surface theta_e + '
                        'arctan(k_phi v_r y_e)', 's/m^2', 0.0, lo_open=True)
    den_min: float = spec(0.2, 'coupled, smc_sign: lower bound of the divisor 1 + x_e '
                          'dphi/dy_e of omega_c', '', 0.0, 1.0, lo_open=True)
    ism_offset: float = spec(0.3, 'offset_ism: distance b of the controlled point ahead of '
                             'the axle (more than the base\'s centre-of-rotation offset)',
                             'm', 0.0, 10.0, lo_open=True)
    ism_k: float = spec(1.5, 'offset_ism: reaching gain K of the integral sliding surfaces',
                        '1/s', 0.0, lo_open=True)
    ism_lambda: float = spec(0.5, 'offset_ism: integral gain lambda of sigma = e + lambda '
                             'integral(e)', '1/s', 0.0)
    ism_d_max: float = spec(0.3, 'offset_ism: bound of the integral action K lambda '
                            'integral(e) on each axis (anti-windup)', 'm/s', 0.0)
    ism_psi_tau: float = spec(8.0, 'offset_ism: time constant of the heading-offset estimate '
                              'psi_hat (0: no estimate)', 's', 0.0)
    ism_psi_max: float = spec(0.5, 'offset_ism: bound of |psi_hat|', 'rad', 0.0, 1.5)
    ism_turn_damping: float = spec(0.0, 'offset_ism: turn damping tau_a, the turn command\'s '
                                   'feedback -tau_a d(omega)/dt of the measured turn '
                                   'acceleration (damps the windup of a base whose turn '
                                   'sticks and slips; 0: none)', 's', 0.0, 10.0)
    ism_turn_filter: float = spec(0.05, 'offset_ism: time constant of the filtered derivative '
                                  'of the measured turn rate (ism_turn_damping; 0: the raw '
                                  'difference)', 's', 0.0, 10.0)

    def validate(self) -> None:
        """Require p > q (terminal power q/p in (0, 1)) and G_hat(0) <= G_hat_max."""
        if not self.p > self.q:
            raise ValueError(f'kinematic.q = {self.q!r}: must be < kinematic.p = {self.p!r}')
        if self.g_hat_init > self.g_hat_max:
            raise ValueError(f'kinematic.g_hat_init = {self.g_hat_init!r}: must be <= '
                             f'kinematic.g_hat_max = {self.g_hat_max!r}')


@dataclasses.dataclass(frozen=True)
class FuzzyParams(Params):
    """Universes of the fuzzy system of Sec. 3.3 (inputs s2, s2_dot; output G)."""

    SECTION = 'fuzzy'
    s2_range: float = spec(1.0, 'half-width of the s2 universe [-r, r]', 'm', 0.0, lo_open=True)
    s2_dot_range: float = spec(4.0, 'half-width of the s2_dot universe', 'm/s', 0.0,
                               lo_open=True)
    g_range: float = spec(1.0, 'half-width of the output G universe', 'm/s', 0.0, lo_open=True)
    universe_points: float = spec(201, 'samples of each universe (4n+1)', '', 21, 2001,
                                  integer=True)
    surface_points: float = spec(401, 'control-surface nodes per input axis (4n+1)', '', 21,
                                 1001, integer=True)

    def validate(self) -> None:
        """Odd sample counts keep 0 and the set peaks on the grids."""
        for name in ('universe_points', 'surface_points'):
            if int(getattr(self, name)) % 4 != 1:
                raise ValueError(f'fuzzy.{name} = {getattr(self, name)!r}: must be 4n+1 so '
                                 'that 0 and the set peaks at +-r/2 lie on the grid')


@dataclasses.dataclass(frozen=True)
class DynamicParams(Params):
    """Gains of the exponential sliding mode torque law, eq. (50)-(53)."""

    SECTION = 'dynamic'
    epsilon_v: float = spec(80.0, 'switching gain epsilon_1 on s3 = v_c - v', 'm/s^2', 0.0)
    epsilon_omega: float = spec(80.0, 'switching gain epsilon_2 on s4 = omega_c - omega',
                                'rad/s^2', 0.0)
    mu_v: float = spec(30.0, 'proportional gain mu_1 on s3', '1/s', 0.0, lo_open=True)
    mu_omega: float = spec(30.0, 'proportional gain mu_2 on s4', '1/s', 0.0, lo_open=True)
    delta_v: float = spec(0.95, 'boundary layer delta_1 on s3', 'm/s', 0.0, lo_open=True)
    delta_omega: float = spec(0.95, 'boundary layer delta_2 on s4', 'rad/s', 0.0, lo_open=True)
    derivative_time_constant: float = spec(
        0.005, 'time constant of the low-pass filter on the derivative of V_c', 's', 0.0)
    tau_max: float = spec(INF, 'wheel torque limit |tau| (inf: none)', 'N*m', 0.0,
                          lo_open=True, allow_inf=True)


@dataclasses.dataclass(frozen=True)
class LimitParams(Params):
    """Velocity, acceleration and wheel-speed limits on the kinematic command (Assumption 1)."""

    SECTION = 'limits'
    v_max: float = spec(INF, 'linear velocity limit |v_c|', 'm/s', 0.0, lo_open=True,
                        allow_inf=True)
    omega_max: float = spec(INF, 'angular velocity limit |omega_c|', 'rad/s', 0.0,
                            lo_open=True, allow_inf=True)
    accel_v_max: float = spec(INF, 'linear acceleration limit', 'm/s^2', 0.0, lo_open=True,
                              allow_inf=True)
    accel_omega_max: float = spec(INF, 'angular acceleration limit', 'rad/s^2', 0.0,
                                  lo_open=True, allow_inf=True)
    wheel_speed_max: float = spec(INF, 'wheel angular speed limit (scales v and omega together)',
                                  'rad/s', 0.0, lo_open=True, allow_inf=True)


@dataclasses.dataclass(frozen=True)
class ChannelParams(Params):
    """One disturbance channel: a shape active on the window start < t < end."""

    SECTION = 'disturbance'
    shape: str = spec('sine', 'shape', choices=('none', 'sine', 'step', 'noise'))
    amplitude: float = spec(0.0, 'amplitude (sine, step) or RMS (noise), in the unit of the '
                            'channel')
    start: float = spec(4.0, 'window start (exclusive)', 's', 0.0)
    end: float = spec(5.0, 'window end (exclusive; inf for always)', 's', 0.0, allow_inf=True)
    frequency: float = spec(1.0, 'sine: angular frequency', 'rad/s', 0.0)
    phase: float = spec(-math.pi, 'sine: phase, A sin(f t + phase)', 'rad')
    bandwidth: float = spec(5.0, 'noise: highest frequency', 'Hz', 0.0, lo_open=True)
    seed: float = spec(0, 'noise: random seed', '', 0, 2 ** 31 - 1, integer=True)
    # Dotted name used in error messages; not a parameter (no metadata).
    section: str = dataclasses.field(default='disturbance', compare=False, repr=False)

    def validate(self) -> None:
        """Require start <= end."""
        if self.end < self.start:
            raise ValueError(f'{self.section}.end = {self.end!r}: must be >= start = '
                             f'{self.start!r}')


def _channel(section: str, amplitude: float) -> Any:
    return dataclasses.field(
        default_factory=lambda: ChannelParams(amplitude=amplitude,
                                              section=f'disturbance.{section}'))


@dataclasses.dataclass(frozen=True)
class DisturbanceParams:
    """The four disturbance channels: kinematic dv, d_omega (eq. 58), dynamic R (eq. 59)."""

    SECTION = 'disturbance'
    dv: ChannelParams = _channel('dv', 1.0)
    domega: ChannelParams = _channel('domega', 2.0)
    r_v: ChannelParams = _channel('r_v', 2.5)
    r_omega: ChannelParams = _channel('r_omega', 1.5)

    CHANNELS = ('dv', 'domega', 'r_v', 'r_omega')
    KINEMATIC = ('dv', 'domega')  # the channels a velocity-controlled base feels
    DYNAMIC = ('r_v', 'r_omega')  # the channels the MuJoCo plant feels under torques
    UNITS = {'dv': 'm/s', 'domega': 'rad/s', 'r_v': 'N', 'r_omega': 'N*m'}

    @staticmethod
    def channel(section: str, **kw: Any) -> ChannelParams:
        """Build one validated channel named ``disturbance.<section>``."""
        return ChannelParams(section=f'disturbance.{section}', **kw)

    def window(self, channels: tuple[str, ...] = CHANNELS) -> tuple[float, float]:
        """Earliest start and latest end over the active ``channels`` [s]."""
        active = [c for c in (getattr(self, ch) for ch in channels)
                  if c.shape != 'none' and c.amplitude != 0.0]
        if not active:
            return INF, INF
        return min(c.start for c in active), max(c.end for c in active)


@dataclasses.dataclass(frozen=True)
class PlantParams(Params):
    """The simulated plant: true model (may differ from the nominal one) and integration."""

    SECTION = 'plant'
    model: str = spec('torque', "plant model: torque (the paper's robot, eq. 3 and 40), "
                      'velocity (a velocity-controlled base, base.*) or mujoco (a MuJoCo '
                      'physics model, plant.mjcf and physics.*)',
                      choices=('torque', 'velocity', 'mujoco'))
    mass_scale: float = spec(1.0, 'true mass / nominal mass (model mismatch)', '', 0.0,
                             lo_open=True)
    inertia_scale: float = spec(1.0, 'true inertia / nominal inertia', '', 0.0, lo_open=True)
    substeps: float = spec(1, 'RK4 sub-steps per control step (velocity model: also the '
                           'resolution dt/substeps of base.delay)', '', 1, 1000, integer=True)
    odom_noise_xy: float = spec(0.0, 'std of the position noise on odometry', 'm', 0.0)
    odom_noise_theta: float = spec(0.0, 'std of the heading noise on odometry', 'rad', 0.0)
    noise_seed: float = spec(0, 'seed of the odometry noise', '', 0, 2 ** 31 - 1, integer=True)
    # plant.model: mujoco (fsmc_ros/physics, doc/physics.md)
    mjcf: str = spec('robots/paper_robot.xml', 'mujoco: the robot and ground, an MJCF (or a '
                     'URDF MuJoCo compiles); a relative path is looked up like a config file',
                     text=True)
    left_wheel_joints: tuple = spec(('left_wheel_joint',), 'mujoco: the hinge joints of the '
                                    'left wheels, one or more (as diff_drive_controller\'s '
                                    'left_wheel_names)', text=True)
    right_wheel_joints: tuple = spec(('right_wheel_joint',), 'mujoco: the hinge joints of the '
                                     'right wheels, one or more', text=True)
    actuation: str = spec('torque', "mujoco: what drives the wheels: torque (the dynamic "
                          "controller's tau_R, tau_L on motor actuators, eq. 50-53) or "
                          'velocity (/cmd_vel through base.* limits and delay to wheel '
                          'velocity servos)', choices=('torque', 'velocity'))

    @property
    def commands_velocity(self) -> bool:
        """Whether the kinematic command drives the plant directly (no dynamic controller)."""
        return self.model == 'velocity' or (self.model == 'mujoco'
                                            and self.actuation == 'velocity')

    @property
    def has_truth(self) -> bool:
        """Whether a run records the true pose beside the odometry (x_true, ...)."""
        return self.model != 'torque'


@dataclasses.dataclass(frozen=True)
class PhysicsParams(Params):
    """
    The world of a MuJoCo plant (``plant.model: mujoco``): step, ground, payload, servos.

    ``friction`` 0 keeps the MJCF's own. The servos are the package's (the MJCF's actuators
    on the wheel joints are replaced: :mod:`fsmc_ros.physics.model`).
    """

    SECTION = 'physics'
    timestep: float = spec(0.001, 'physics step (at least 500 Hz; scenario.dt must be a whole '
                           'number of them)', 's', 1e-5, 0.002)
    friction: float = spec(0.0, 'sliding friction of the wheels and the floor (0: the '
                           "MJCF's)", '', 0.0, 5.0)
    payload_mass: float = spec(0.0, 'mass of a payload fixed to base_link', 'kg', 0.0, 1000.0)
    payload_offset: tuple = spec((0.0, 0.0, 0.0), "payload's centre of mass in base_link "
                                 '(x forward, y left, z up)', 'm', -5.0, 5.0)
    slope: float = spec(0.0, 'inclination of the ground (gravity tilted: the odom frame lies '
                        'in the slope)', 'rad', 0.0, 0.6)
    slope_direction: float = spec(0.0, 'direction in the odom frame in which the ground '
                                  'descends (0: +x)', 'rad', -math.pi, math.pi)
    motor_torque_max: float = spec(0.0, 'torque actuation: the wheel motors\' torque limit (0: '
                                   'none)', 'N*m', 0.0)
    servo_kp: float = spec(400.0, 'velocity actuation: wheel servo gain on the integrated '
                           'speed error (a PI loop on wheel speed: kp is its integral gain)',
                           'N*m/rad', 0.0, lo_open=True)
    servo_kv: float = spec(40.0, 'velocity actuation: wheel servo gain on the wheel speed',
                           'N*m*s/rad', 0.0)
    servo_torque_max: float = spec(40.0, 'velocity actuation: wheel servo torque limit',
                                   'N*m', 0.0, lo_open=True)


@dataclasses.dataclass(frozen=True)
class BaseParams(Params):
    """
    A velocity-controlled base (``plant.model: velocity``): its own speed limiter, then wheels.

    The limiter is that of diff_drive_controller (``linear.x.*``, ``angular.z.*``): jerk, then
    acceleration, then velocity, once per control step. The wheel-speed set points are delayed
    by ``delay_steps`` control steps plus ``delay`` seconds, then followed with a first-order
    lag; the wheels may slip; odometry integrates quantized encoder readings.
    """

    SECTION = 'base'
    v_max: float = spec(INF, "base speed limiter: |v| (diff_drive's linear.x.max_velocity)",
                        'm/s', 0.0, lo_open=True, allow_inf=True)
    accel_v_max: float = spec(INF, 'base speed limiter: |dv/dt| (linear.x.max_acceleration)',
                              'm/s^2', 0.0, lo_open=True, allow_inf=True)
    jerk_v_max: float = spec(INF, 'base speed limiter: |d2v/dt2| (linear.x.max_jerk)', 'm/s^3',
                             0.0, lo_open=True, allow_inf=True)
    omega_max: float = spec(INF, 'base speed limiter: |omega| (angular.z.max_velocity)',
                            'rad/s', 0.0, lo_open=True, allow_inf=True)
    accel_omega_max: float = spec(INF, 'base speed limiter: |d omega/dt| '
                                  '(angular.z.max_acceleration)', 'rad/s^2', 0.0,
                                  lo_open=True, allow_inf=True)
    jerk_omega_max: float = spec(INF, 'base speed limiter: |d2 omega/dt2| '
                                 '(angular.z.max_jerk)', 'rad/s^3', 0.0, lo_open=True,
                                 allow_inf=True)
    delay_steps: float = spec(0, 'command delay in whole control steps', '', 0, 100,
                              integer=True)
    delay: float = spec(0.0, 'further command delay (rounded to dt / plant.substeps)', 's',
                        0.0, 1.0)
    wheel_time_constant: float = spec(0.0, 'time constant of the first-order wheel-speed '
                                      'lag (0: none)', 's', 0.0, 10.0)
    slip_right: float = spec(0.0, 'right wheel slip ratio: ground speed = (1 - slip) R w',
                             '', 0.0, 0.9)
    slip_left: float = spec(0.0, 'left wheel slip ratio', '', 0.0, 0.9)
    encoder_ticks_per_rev: float = spec(0, 'encoder resolution of the odometry (0: exact '
                                        'wheel angles)', '1/rev', 0, 10_000_000, integer=True)
    # What the base does that its wheels do not say (skid steer, floor, slope; the
    # controller's robot.* does not know it): doc/real_bases.md.
    v_gain: float = spec(1.0, 'ground speed over the speed the wheels command (tyre '
                         'deflection, payload, floor)', '', 0.1, 2.0)
    omega_gain: float = spec(1.0, 'turn rate over the rate the wheel speeds command (skid '
                             'steer: 0.3-1.0, the inverse of the track expansion factor)', '',
                             0.1, 2.0)
    icr_offset: float = spec(0.0, 'displacement of the instantaneous centre of rotation along '
                             'the body x axis (skid steer): lateral velocity = -icr_offset '
                             'omega', 'm', -1.0, 1.0)
    omega_stiction: float = spec(0.0, 'turn deadband: a wheel-speed differential commanding '
                                 'less than this turn rate does not turn the base (Coulomb '
                                 'friction moment of the tyres)', 'rad/s', 0.0, 2.0)
    v_bias: float = spec(0.0, 'constant ground-speed bias (a slope)', 'm/s', -1.0, 1.0)
    omega_bias: float = spec(0.0, 'constant turn-rate bias (a pulling wheel)', 'rad/s', -2.0,
                             2.0)
    odometry: str = spec('encoders', "what /odom reports: encoders (the wheels' odometry, as "
                         "diff_drive_controller's) or truth (a localisation or a simulator's "
                         'ground truth)', choices=('encoders', 'truth'))
    # Richer structures (core/base.py, doc/real_bases.md); the defaults leave them off.
    v_natural_frequency: float = spec(0.0, 'natural frequency of a second-order response of '
                                      'the v axis (wheel-speed loop that overshoots, soft '
                                      'tyres), replacing its first-order lag (0: off)',
                                      'rad/s', 0.0, 1000.0)
    v_damping: float = spec(1.0, 'damping ratio of the second-order v response (< 1: '
                            'overshoot and ringing)', '', 0.01, 10.0)
    omega_natural_frequency: float = spec(0.0, 'natural frequency of a second-order response '
                                          'of the omega axis, replacing its first-order lag '
                                          '(0: off)', 'rad/s', 0.0, 1000.0)
    omega_damping: float = spec(1.0, 'damping ratio of the second-order omega response', '',
                                0.01, 10.0)
    omega_breakaway: float = spec(0.0, 'turn breakaway (stick-slip): at rest in turn, the base '
                                  'does not turn until the wheels command more than this '
                                  'turn rate (0: off)', 'rad/s', 0.0, 2.0)
    omega_kinetic: float = spec(0.0, 'turn resistance while slipping (<= omega_breakaway): '
                                'the turn rate is the command less this until it sticks '
                                'again', 'rad/s', 0.0, 2.0)
    omega_slip_time: float = spec(0.0, 'time constant of the slip taking hold after a '
                                  'breakaway: the turn resistance falls from omega_breakaway '
                                  'to omega_kinetic with it (a chassis that breaks loose '
                                  'gradually; 0: at once)', 's', 0.0, 10.0)
    drift_x: float = spec(0.0, 'world-frame drift (a slope): velocity along the odom x axis, '
                          'whatever the heading', 'm/s', -1.0, 1.0)
    drift_y: float = spec(0.0, 'world-frame drift: velocity along the odom y axis', 'm/s',
                          -1.0, 1.0)
    v_lag_per_turn: float = spec(0.0, "turn lag of v (skid steer: it speeds up more slowly "
                                 'while turning): the v axis runs 1 + this times |omega| '
                                 'slower, omega the turn rate its wheels are set to (its lag '
                                 'longer, its natural frequency lower; 0: off)', 's/rad', 0.0,
                                 10.0)

    def validate(self) -> None:
        """Require omega_kinetic <= omega_breakaway (stiction above the kinetic level)."""
        if self.omega_kinetic > self.omega_breakaway:
            raise ValueError(f'base.omega_kinetic = {self.omega_kinetic!r}: must be <= '
                             f'base.omega_breakaway = {self.omega_breakaway!r} (the level '
                             'that breaks the base loose is above the one that keeps it '
                             'slipping)')


@dataclasses.dataclass(frozen=True)
class ScenarioParams(Params):
    """What to run: trajectory, reference form, duration, step, initial error (Sec. 5)."""

    SECTION = 'scenario'
    trajectory: str = spec('circle', 'reference trajectory',
                           choices=('circle', 'sine', 'specific', 'figure8', 'line'))
    reference: str = spec('paper', 'reference form: paper (theta_r = omega_r t) or consistent',
                          choices=('paper', 'consistent'))
    duration: float = spec(10.0, 'simulated duration', 's', 0.0, 1e6, lo_open=True)
    dt: float = spec(0.001, 'control step', 's', 0.0, 1.0, lo_open=True)
    initial_error: Any = spec(
        'auto', 'initial error (x_r - x, y_r - y, theta_r - theta) at t = 0, world frame; '
        "auto: the paper's Sec. 5, (2, 1, pi/6), and (3, 2, pi/6) for specific", 'm, m, rad',
        -1e3, 1e3, auto=True)
    threshold: float = spec(0.05, 'position-error threshold of the convergence time', 'm', 0.0,
                            lo_open=True)
    v_r: float = spec(2.0, 'reference linear velocity of the paper references', 'm/s', 0.0,
                      100.0)
    omega_r: float = spec(2.0, 'reference angular velocity of the paper references',
                          'rad/s', -100.0, 100.0)
    time_scale: Any = spec('auto', 'slow the reference down by this factor (same path, '
                           't -> t / time_scale); auto: the smallest >= 1 that keeps it '
                           'within time_scale_margin of the limits', '', 0.0, 1000.0,
                           lo_open=True, auto=True)
    time_scale_margin: float = spec(0.8, 'share of the velocity, wheel-speed and '
                                    'acceleration limits an auto-timed reference may use',
                                    '', 0.0, 1.0, lo_open=True)
    anchor: str = spec('origin', 'where an analytic trajectory starts: origin (its '
                       'equations as written, the paper) or start_pose (moved rigidly to '
                       "start at the robot's pose of the generator's first /odom; for a real "
                       'base)', choices=('origin', 'start_pose'))

    def validate(self) -> None:
        """Three initial errors; at least two steps."""
        if self.initial_error != 'auto' and len(self.initial_error) != 3:
            raise ValueError(f'scenario.initial_error = {list(self.initial_error)!r}: expected '
                             '3 numbers (x, y, theta)')
        if self.duration < 2 * self.dt:
            raise ValueError(f'scenario.duration = {self.duration!r}: must be >= 2 dt')


@dataclasses.dataclass(frozen=True)
class PathParams(Params):
    """Following a route (waypoint file or nav_msgs/Path): speed profile and arrival."""

    SECTION = 'path'
    v_cruise: float = spec(0.0, "cruise speed along a path (0: the scenario's v_r); a file's "
                           'v column caps it per waypoint', 'm/s', 0.0, 100.0)
    accel_max: float = spec(0.5, 'tangential acceleration and deceleration of a path '
                            'reference (also at most limit_fraction * limits.accel_v_max)',
                            'm/s^2', 0.0, lo_open=True)
    lateral_accel_max: float = spec(1.0, 'lateral acceleration v^2 |kappa| of a path reference',
                                    'm/s^2', 0.0, lo_open=True)
    angular_accel_max: float = spec(2.0, 'angular acceleration of a path reference (also at '
                                    'most limit_fraction * limits.accel_omega_max)', 'rad/s^2',
                                    0.0, lo_open=True)
    turn_rate_max: float = spec(1.0, 'angular speed of a turn in place (also within limits.*)',
                                'rad/s', 0.0, lo_open=True)
    limit_fraction: float = spec(0.9, 'share of limits.* (v, omega, wheel speed, accelerations) '
                                 'a path reference may use: headroom for the feedback', '',
                                 0.0, 1.0, lo_open=True)
    cusp: str = spec('turn_in_place', 'at a cusp (the route reverses): stop and turn in place, '
                     'or refuse the path', choices=('turn_in_place', 'refuse'))
    cusp_angle: float = spec(2.0, 'a waypoint where the route turns by more than this is a '
                             'cusp', 'rad', 0.0, math.pi, lo_open=True)
    goal_tolerance: float = spec(0.05, 'distance to the goal within which it is reached', 'm',
                                 0.0, lo_open=True)
    yaw_goal_tolerance: float = spec(0.1, 'heading error within which the goal yaw (when the '
                                     'path gives one) is reached', 'rad', 0.0, math.pi,
                                     lo_open=True)
    goal_speed_tolerance: float = spec(0.02, 'robot speed below which it is at rest at the goal',
                                       'm/s', 0.0, lo_open=True)
    goal_omega_tolerance: float = spec(INF, 'turn rate below which the robot is at rest at the '
                                       'goal (Nav2 StoppedGoalChecker rot_stopped_velocity; '
                                       'inf: not checked)', 'rad/s', 0.0, lo_open=True,
                                       allow_inf=True)
    k_rho: float = spec(1.0, 'arrival: distance gain of the point-stabilizing law', '1/s', 0.0,
                        lo_open=True)
    k_alpha: float = spec(3.0, 'arrival: bearing gain of the point-stabilizing law', '1/s',
                          0.0, lo_open=True)
    k_yaw: float = spec(2.0, 'arrival: gain of the final turn to the goal yaw', '1/s', 0.0,
                        lo_open=True)
    observer_tau: float = spec(0.0, 'arrival: time constant of the velocity disturbance '
                               'observer that holds the goal against biases and a turn '
                               'deadband (0: none)', 's', 0.0, 100.0)
    settle_time: float = spec(0.5, 'a path run ends this long after the goal is reached', 's',
                              0.0)
    goal_timeout: float = spec(30.0, 'a path run gives up this long after the reference ends',
                               's', 0.0, lo_open=True)


@dataclasses.dataclass(frozen=True)
class Config:
    """A complete parameter set: everything a simulation or the node graph needs."""

    robot: RobotParams = dataclasses.field(default_factory=RobotParams)
    kinematic: KinematicParams = dataclasses.field(default_factory=KinematicParams)
    fuzzy: FuzzyParams = dataclasses.field(default_factory=FuzzyParams)
    dynamic: DynamicParams = dataclasses.field(default_factory=DynamicParams)
    limits: LimitParams = dataclasses.field(default_factory=LimitParams)
    plant: PlantParams = dataclasses.field(default_factory=PlantParams)
    base: BaseParams = dataclasses.field(default_factory=BaseParams)
    physics: PhysicsParams = dataclasses.field(default_factory=PhysicsParams)
    disturbance: DisturbanceParams = dataclasses.field(default_factory=DisturbanceParams)
    scenario: ScenarioParams = dataclasses.field(default_factory=ScenarioParams)
    path: PathParams = dataclasses.field(default_factory=PathParams)

    def replace(self, **sections: Any) -> Config:
        """Return a copy with whole sections replaced."""
        return dataclasses.replace(self, **sections)

    def with_values(self, **dotted: Any) -> Config:
        """Return a copy with values changed by dotted name, e.g. ``kinematic__k=20``."""
        flat = flatten(self)
        for key, value in dotted.items():
            flat[key.replace('__', '.')] = value
        return config_from_flat(flat)


# The flat (non-disturbance) sections of a Config and their parameter classes.
SECTION_CLASSES = {
    'robot': RobotParams,
    'kinematic': KinematicParams,
    'fuzzy': FuzzyParams,
    'dynamic': DynamicParams,
    'limits': LimitParams,
    'plant': PlantParams,
    'base': BaseParams,
    'physics': PhysicsParams,
    'scenario': ScenarioParams,
    'path': PathParams,
}


class ConfigError(ValueError):
    """A parameter file or value that cannot be used; the message names the problem."""


def shorten(text: str) -> str:
    """Cut an error message to ``MAX_MESSAGE`` characters (values can be long lists)."""
    return text if len(text) <= MAX_MESSAGE else text[:MAX_MESSAGE] + '...'


def flatten(config: Config) -> dict[str, Any]:
    """Every parameter of a config as ``{'section.name': value}`` (lists for tuples)."""
    flat: dict[str, Any] = {}
    for section in dataclasses.fields(Config):
        obj = getattr(config, section.name)
        if isinstance(obj, DisturbanceParams):
            for ch in DisturbanceParams.CHANNELS:
                _flatten_params(getattr(obj, ch), f'disturbance.{ch}', flat)
        else:
            _flatten_params(obj, section.name, flat)
    return flat


def _flatten_params(obj: Params, prefix: str, flat: dict[str, Any]) -> None:
    for f in dataclasses.fields(obj):
        if f.metadata:
            value = getattr(obj, f.name)
            flat[f'{prefix}.{f.name}'] = list(value) if isinstance(value, tuple) else value


def parameter_specs() -> dict[str, dict[str, Any]]:
    """Metadata (desc, unit, range, default) of every parameter, keyed by dotted name."""
    specs: dict[str, dict[str, Any]] = {}
    defaults = flatten(Config())
    for section, cls in SECTION_CLASSES.items():
        for name, _, meta in cls.field_specs():
            key = f'{section}.{name}'
            specs[key] = dict(meta, default=defaults[key])
    for ch in DisturbanceParams.CHANNELS:
        for name, _, meta in ChannelParams.field_specs():
            if meta:
                key = f'disturbance.{ch}.{name}'
                unit = meta['unit'] or DisturbanceParams.UNITS[ch]
                specs[key] = dict(meta, unit=unit, default=defaults[key])
    return specs


def config_from_flat(flat: Mapping[str, Any]) -> Config:
    """Build a validated ``Config`` from dotted keys; unknown keys raise ``ConfigError``."""
    known = flatten(Config())
    values: dict[str, Any] = dict(known)
    for key, value in flat.items():
        if key not in known:
            raise ConfigError(f'unknown parameter: {key}')
        values[key] = value
    grouped: dict[str, dict[str, Any]] = {}
    for key, value in values.items():
        section, _, name = key.partition('.')
        if isinstance(value, list):
            value = tuple(value)
        grouped.setdefault(section, {})[name] = value
    try:
        sections: dict[str, Any] = {name: cls(**grouped[name])
                                    for name, cls in SECTION_CLASSES.items()}
        channels = {}
        for ch in DisturbanceParams.CHANNELS:
            kw = {k.split('.', 1)[1]: v for k, v in grouped['disturbance'].items()
                  if k.split('.', 1)[0] == ch}
            channels[ch] = DisturbanceParams.channel(ch, **kw)
        sections['disturbance'] = DisturbanceParams(**channels)
    except TypeError as exc:  # a wrong type reached a comparison
        raise ConfigError(shorten(str(exc))) from None
    except ValueError as exc:
        raise ConfigError(shorten(str(exc))) from None
    return Config(**sections)
