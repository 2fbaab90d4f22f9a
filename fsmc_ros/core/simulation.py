"""
Offline closed loop: trajectory -> kinematic controller -> dynamic controller -> plant.

At each step k (t_k = k dt) the controllers see the plant state at t_k (plus odometry noise
when configured), the torques are held over [t_k, t_k + dt] while the plant integrates, and
every signal of the step is recorded. The node graph in lockstep runs the same sequence over
ROS topics, and must give the same result.

With ``plant.model: velocity`` there is no dynamic controller: the kinematic command goes to
the velocity base of :mod:`fsmc_ros.core.base`, the controller steps at the odometry rate
1/dt on the base's odometry (plus noise), and the torque signals are recorded as zero (their
metrics are then undefined). The true pose is recorded as ``x_true``, ``y_true``,
``theta_true`` beside the odometry's ``x``, ``y``, ``theta``.
"""

from __future__ import annotations

import dataclasses
from typing import Any
from collections.abc import Iterator

import numpy as np

from fsmc_ros.core.base import base_coefficients, COEFFICIENTS as BASE_COEFFICIENTS
from fsmc_ros.core.base import VelocityBase
from fsmc_ros.core.disturbance import Disturbance
from fsmc_ros.core.dynamic import DynamicController
from fsmc_ros.core.fuzzy import FuzzyGain
from fsmc_ros.core.kinematic import KinematicController
from fsmc_ros.core.limits import controller_limits
from fsmc_ros.core.params import Config
from fsmc_ros.core.plant import OdometryNoise, Plant
from fsmc_ros.core.trajectory import (config_time_scale, TimeScale, Trajectory,
                                      trajectory_from_scenario)

# Recorded signals, in this order (units in SIGNAL_UNITS).
SIGNALS: tuple[str, ...] = (
    't', 'x', 'y', 'theta', 'v', 'omega', 'phi_r', 'phi_l',
    'x_r', 'y_r', 'theta_r', 'v_r', 'omega_r',
    'x_e', 'y_e', 'theta_e', 's1', 's2', 's2_dot', 'g', 'g_hat', 'v_c', 'omega_c',
    'v_c_dot', 'omega_c_dot', 's3', 's4', 'tau_r', 'tau_l', 'dv', 'domega', 'r_v', 'r_omega',
    'd_v_hat', 'd_omega_hat', 'psi_hat',
)
SIGNAL_UNITS: dict[str, str] = {
    't': 's', 'x': 'm', 'y': 'm', 'theta': 'rad', 'v': 'm/s', 'omega': 'rad/s',
    'phi_r': 'rad', 'phi_l': 'rad', 'x_r': 'm', 'y_r': 'm', 'theta_r': 'rad', 'v_r': 'm/s',
    'omega_r': 'rad/s', 'x_e': 'm', 'y_e': 'm', 'theta_e': 'rad', 's1': 'rad/s', 's2': 'm',
    's2_dot': 'm/s', 'g': 'm/s', 'g_hat': 'm/s', 'v_c': 'm/s', 'omega_c': 'rad/s',
    'v_c_dot': 'm/s^2', 'omega_c_dot': 'rad/s^2', 's3': 'm/s', 's4': 'rad/s', 'tau_r': 'N*m',
    'tau_l': 'N*m', 'dv': 'm/s', 'domega': 'rad/s', 'r_v': 'N', 'r_omega': 'N*m',
    'd_v_hat': 'm/s', 'd_omega_hat': 'rad/s', 'psi_hat': 'rad',
}
# Recorded after SIGNALS by the velocity model: the true pose (x, y, theta are odometry).
TRUTH_SIGNALS: tuple[str, ...] = ('x_true', 'y_true', 'theta_true')
# Signals that do not exist for the velocity model (recorded as zero, left out of metrics).
TORQUE_ONLY = ('tau_r', 'tau_l')


@dataclasses.dataclass
class SimResult:
    """Time series of one closed-loop run: ``result['x_e']`` or ``result.x_e`` (arrays)."""

    data: dict[str, np.ndarray]
    config: Config
    trajectory: str
    reference: str
    time_scale: TimeScale = TimeScale(1.0, '', False)
    engine: str = 'compiled'  # the loop that ran: compiled or interpreted

    def __getattr__(self, name: str) -> np.ndarray:
        """Signal by attribute."""
        data = self.__dict__.get('data')
        if data is not None and name in data:
            return data[name]
        raise AttributeError(name)

    def __getitem__(self, name: str) -> np.ndarray:
        """Signal by name."""
        return self.data[name]

    @property
    def disturbance_window(self) -> tuple[float, float]:
        """(start, end) of the injected disturbance [s] (inf, inf when none)."""
        return disturbance_window(self.config)

    def metrics(self, threshold: float | None = None) -> dict[str, Any]:
        """Table 1 metrics of this run (see :mod:`fsmc_ros.core.metrics`)."""
        from fsmc_ros.core.metrics import compute_metrics
        thr = self.config.scenario.threshold if threshold is None else threshold
        return compute_metrics(metric_series(self.data, self.config), self.disturbance_window,
                               thr)


def disturbance_window(config: Config) -> tuple[float, float]:
    """
    Return (start, end) [s] of the disturbances the plant model feels.

    A velocity base feels dv, d_omega; the MuJoCo plant under torques R_v, R_omega only
    (:mod:`fsmc_ros.physics.plant`); the torque robot all four.
    """
    d = config.disturbance
    if config.plant.commands_velocity:
        return d.window(d.KINEMATIC)
    return d.window(d.DYNAMIC) if config.plant.model == 'mujoco' else d.window()


def metric_series(data: dict[str, np.ndarray], config: Config) -> dict[str, np.ndarray]:
    """Return the recorded series the metrics use (no torques for the velocity model)."""
    if config.plant.commands_velocity:
        return {k: v for k, v in data.items() if k not in TORQUE_ONLY}
    return data


def step_count(duration: float, dt: float) -> int:
    """Return the number of control steps in a run of ``duration`` [s] at ``dt`` [s]."""
    return int(round(duration / dt))


def closed_loop(kin: KinematicController, dyn: DynamicController, plant: Plant, dist: Any,
                noise: Any, refs: Any, n: int, dt: float,
                truth: bool = False) -> Iterator[tuple[Any, ...]]:
    """
    Advance the loop over steps 0..n and yield each step's signals in :data:`SIGNALS` order.

    The one step sequence of the offline runs, single (floats) and batch (arrays): at
    t_k = k dt the controllers see the measured state, then the plant integrates over
    [t_k, t_k + dt] with the torques held. ``refs`` holds the reference over the steps.
    ``truth``: the plant has an odometry (``plant.odometry(dt)``, the MuJoCo plant) that
    the controllers see, and :data:`TRUTH_SIGNALS` follow SIGNALS.
    """
    ref_lists = [a.tolist() for a in refs[:5]]
    kin_step, dyn_step, plant_step = kin.step, dyn.step, plant.step
    for k in range(n + 1):
        t = k * dt
        if truth:
            x, y, theta, v, omega = plant.odometry(dt if k > 0 else None)
            true_pose = plant.state
            phi_r, phi_l = true_pose[5], true_pose[6]
        else:
            x, y, theta, v, omega, phi_r, phi_l = plant.state
        if noise.enabled:
            nx, ny, nth = noise.sample()
            x, y, theta = x + nx, y + ny, theta + nth
        x_r, y_r, th_r = ref_lists[0][k], ref_lists[1][k], ref_lists[2][k]
        v_r, w_r = ref_lists[3][k], ref_lists[4][k]
        ko = kin_step(t, dt, x, y, theta, v, omega, x_r, y_r, th_r, v_r, w_r)
        do = dyn_step(t, dt, ko[0], ko[1], v, omega)
        d = dist(t)
        row = (t, x, y, theta, v, omega, phi_r, phi_l, x_r, y_r, th_r, v_r, w_r,
               ko[2], ko[3], ko[4], ko[5], ko[6], ko[7], ko[8], ko[9], ko[0], ko[1],
               do[4], do[5], do[2], do[3], do[0], do[1], d[0], d[1], d[2], d[3],
               ko[11], ko[12], ko[13])
        yield row + tuple(true_pose[:3]) if truth else row
        if k < n:
            plant_step(t, dt, do[0], do[1])


def closed_loop_velocity(kin: KinematicController, base: VelocityBase, dist: Any, noise: Any,
                         refs: Any, n: int, dt: float) -> Iterator[tuple[Any, ...]]:
    """
    Advance the velocity model over steps 0..n; yield SIGNALS, then TRUTH_SIGNALS.

    At t_k = k dt the base reports its odometry (plus noise), the kinematic controller
    computes the command, and the base applies it over [t_k, t_k + dt] (after its limiter,
    delay and lag). Single (floats) and batch (arrays) alike.
    """
    ref_lists = [a.tolist() for a in refs[:5]]
    kin_step, base_step, odometry = kin.step, base.step, base.odometry
    zero = 0.0 * base.state[0]
    for k in range(n + 1):
        t = k * dt
        x, y, theta, v, omega = odometry(dt if k > 0 else None)
        if noise.enabled:
            nx, ny, nth = noise.sample()
            x, y, theta = x + nx, y + ny, theta + nth
        x_r, y_r, th_r = ref_lists[0][k], ref_lists[1][k], ref_lists[2][k]
        v_r, w_r = ref_lists[3][k], ref_lists[4][k]
        ko = kin_step(t, dt, x, y, theta, v, omega, x_r, y_r, th_r, v_r, w_r)
        d = dist(t)
        xt, yt, tht, _, _, phi_r, phi_l = base.state
        yield (t, x, y, theta, v, omega, phi_r, phi_l, x_r, y_r, th_r, v_r, w_r,
               ko[2], ko[3], ko[4], ko[5], ko[6], ko[7], ko[8], ko[9], ko[0], ko[1],
               zero, zero, ko[0] - v, ko[1] - omega, zero, zero, d[0], d[1], d[2], d[3],
               ko[11], ko[12], ko[13], xt, yt, tht)
        if k < n:
            base_step(t, dt, ko[0], ko[1])


def build_trajectory(config: Config) -> tuple[Trajectory, TimeScale]:
    """Build the scenario's trajectory, re-timed to the limits (``scenario.time_scale``)."""
    traj = trajectory_from_scenario(config.scenario)
    scale = config_time_scale(config, traj)
    return (traj.retimed(scale.scale) if scale.scale != 1.0 else traj), scale


def run_frame(config: Config, trajectory: Trajectory | None = None
              ) -> tuple[Trajectory, TimeScale, float, int]:
    """
    Return the reference, its time scale, the step [s] and the step count of a run.

    ``trajectory`` given: it is used as it is (its own time scale, forced); else the
    scenario's, re-timed to the limits (:func:`build_trajectory`).
    """
    if trajectory is not None:
        traj, scale = trajectory, TimeScale(trajectory.time_scale, '', True)
    else:
        traj, scale = build_trajectory(config)
    dt = config.scenario.dt
    return traj, scale, dt, step_count(config.scenario.duration, dt)


def simulate(config: Config = Config(), trajectory: Trajectory | None = None,
             engine: str | None = None) -> SimResult:
    """
    Run the closed loop of ``config`` (scenario, gains, plant, disturbances).

    ``engine``: ``compiled`` (the kernel, compiled first if it is not in the cache),
    ``interpreted`` (:func:`simulate_interpreted`), or None: compiled unless the kernel is
    neither in this process nor in the cache, then interpreted while a background process
    compiles it (:func:`fsmc_ros.core.compiled.single_run_engine`). The results are the
    same bit for bit; ``SimResult.engine`` says which ran.
    """
    from fsmc_ros.core import compiled
    if config.plant.model == 'mujoco':
        raise ValueError('plant.model: mujoco runs through fsmc_ros.physics.simulate')
    traj, scale, dt, n = run_frame(config, trajectory)
    if engine is None:
        engine = compiled.single_run_engine(n)
    if engine == 'interpreted':
        return simulate_interpreted(config, trajectory)
    if engine != 'compiled':
        raise ValueError(f'engine {engine!r}: expected compiled, interpreted or None')
    with compiled.compiling('run_serial'):
        return _simulate_compiled(config, traj, scale, dt, n)


def _simulate_compiled(config: Config, traj: Trajectory, scale: TimeScale, dt: float,
                       n: int) -> SimResult:
    """:func:`simulate` through the kernel's single run (:func:`kernel.run_serial`)."""
    from fsmc_ros.core import kernel
    sc = config.scenario
    velocity = config.plant.model == 'velocity'
    names = SIGNALS + TRUTH_SIGNALS if velocity else SIGNALS
    noise = OdometryNoise(config.plant)
    # The stream of OdometryNoise.sample: three draws per step, in order.
    draws = noise._rng.standard_normal((n + 1, 3)) if noise.enabled else np.zeros((0, 3))
    table, omegas, phases, start, end = Disturbance(config.disturbance).arrays
    times = np.arange(n + 1) * dt
    # One contiguous row per signal, as the interpreted run gives (numpy's sums, hence the
    # metrics, round the same way on them).
    out = np.empty((1, len(names), n + 1))
    coef = (base_coefficients(config.base, config.plant, dt) if velocity
            else (0,) * len(BASE_COEFFICIENTS))
    kernel.run_serial(
        out, np.arange(len(names)), np.array(traj.evaluate(times)[:5], dtype=float),
        np.array([traj.initial_pose(sc.initial_error)], dtype=float),
        np.array([noise.enabled]), draws[None], np.array([noise.sigma_xy]),
        np.array([noise.sigma_theta]), *kernel.model_arguments(config, FuzzyGain(config.fuzzy)),
        np.array([config.robot.mass * config.plant.mass_scale]),
        np.array([config.robot.inertia * config.plant.inertia_scale]),
        int(config.plant.substeps), table[None], omegas[None], phases[None], np.array([start]),
        np.array([end]), np.array([coef], dtype=float), n, dt)
    data = {name: out[0, i] for i, name in enumerate(names)}
    return SimResult(data, config, traj.name, traj.form, scale)


def simulate_interpreted(config: Config = Config(), trajectory: Trajectory | None = None,
                         plant: Any = None) -> SimResult:
    """
    :func:`simulate` step by step through the interpreted classes (:func:`closed_loop`).

    The same source as the compiled loop, run by Python: the reference of the tests and of
    ``fsmc bench``. ``plant``: a plant built by the caller for ``plant.model: mujoco``
    (:class:`fsmc_ros.physics.plant.MujocoPlant`, with the interfaces of both models and
    an odometry), driven by the loop its ``plant.actuation`` names.
    """
    sc = config.scenario
    traj, scale, dt, n = run_frame(config, trajectory)
    kin = KinematicController(config.kinematic, config.fuzzy, controller_limits(config),
                              config.robot)
    dist = Disturbance(config.disturbance)
    noise = OdometryNoise(config.plant)
    refs = traj.evaluate(np.arange(n + 1) * dt)
    rows = list(model_loop(config, kin, dist, noise, refs, n, dt,
                           traj.initial_pose(sc.initial_error), plant))
    names = SIGNALS + TRUTH_SIGNALS if config.plant.has_truth else SIGNALS
    table = np.array(rows, dtype=float)
    data = {name: table[:, i].copy() for i, name in enumerate(names)}
    engine = 'physics' if plant is not None else 'interpreted'
    return SimResult(data, config, traj.name, traj.form, scale, engine)


def model_loop(config: Config, follower: Any, dist: Disturbance, noise: OdometryNoise,
               refs: Any, n: int, dt: float, pose: Any,
               plant: Any = None) -> Iterator[tuple[Any, ...]]:
    """
    Return the closed loop of ``config``'s plant model, placed at ``pose`` (x, y, theta).

    ``follower``: the kinematic controller (or a path follower); ``plant``: a MuJoCo plant
    built by the caller (``plant.model: mujoco``), else the model's own is built here.
    """
    if config.plant.model == 'mujoco' and plant is None:
        raise ValueError('plant.model: mujoco runs through fsmc_ros.physics (a plant to '
                         'pass here)')
    if config.plant.commands_velocity:
        base = plant if plant is not None else VelocityBase(
            config.robot, config.base, config.plant, dist, dt)
        base.reset(*pose)
        return closed_loop_velocity(follower, base, dist, noise, refs, n, dt)
    dyn = DynamicController(config.dynamic, config.robot)
    torque_plant = plant if plant is not None else Plant(config.robot, config.plant, dist)
    torque_plant.reset(*pose)
    return closed_loop(follower, dyn, torque_plant, dist, noise, refs, n, dt,
                       truth=plant is not None)


def time_scale_note(scale: TimeScale, traj: Trajectory) -> str | None:
    """One line saying that (and why) the reference was re-timed, or None."""
    if scale.scale == 1.0:
        return None
    why = (f'scenario.time_scale = {scale.scale:g}' if scale.forced else
           f'its {_LIMIT_NAMES.get(scale.limit, scale.limit)} exceeds the margin of the '
           'limits (scenario.time_scale: auto)')
    return (f'reference {traj.name} re-timed {scale.scale:.3g}x slower (same path): {why}')


_LIMIT_NAMES = {'v': 'speed v_r', 'omega': 'turn rate omega_r', 'wheel': 'wheel speed',
                'accel_v': 'acceleration v_r\'', 'accel_omega': 'angular acceleration omega_r\''}


def run_warnings(result: SimResult, metrics: dict[str, Any]) -> list:
    """Lines to print once for a run: the re-timing, unstable gains, a diverged run."""
    from fsmc_ros.core.discrete import stability_warnings
    config = result.config
    lines = []
    traj = trajectory_from_scenario(config.scenario, result.time_scale.scale)
    note = time_scale_note(result.time_scale, traj)
    if note:
        lines.append(note)
    v_r = float(np.max(np.abs(result.data['v_r'])))
    lines.extend(stability_warnings(config, v_r))
    if metrics.get('diverged'):
        lines.append(f"the run diverged: final position error "
                     f"{metrics['final_position_error']:.3g} m (max "
                     f"{metrics['max_position_error']:.3g} m)" if metrics.get(
                         'final_position_error') is not None else
                     'the run diverged: the error is not finite')
    return lines
