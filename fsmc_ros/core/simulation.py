"""
Offline closed loop: trajectory -> kinematic controller -> dynamic controller -> plant.

At each step k (t_k = k dt) the controllers see the plant state at t_k (plus odometry noise
when configured), the torques are held over [t_k, t_k + dt] while the plant integrates, and
every signal of the step is recorded. The node graph in lockstep runs the same sequence over
ROS topics, and must give the same result.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Dict, Iterator, Optional, Tuple

import numpy as np

from fsmc_ros.core.disturbance import Disturbance
from fsmc_ros.core.dynamic import DynamicController
from fsmc_ros.core.kinematic import KinematicController
from fsmc_ros.core.fuzzy import FuzzyGain
from fsmc_ros.core.params import Config, PlantParams
from fsmc_ros.core.plant import OdometryNoise, Plant
from fsmc_ros.core.trajectory import Trajectory, trajectory_from_scenario

# Recorded signals, in this order (units in SIGNAL_UNITS).
SIGNALS: Tuple[str, ...] = (
    't', 'x', 'y', 'theta', 'v', 'omega', 'phi_r', 'phi_l',
    'x_r', 'y_r', 'theta_r', 'v_r', 'omega_r',
    'x_e', 'y_e', 'theta_e', 's1', 's2', 's2_dot', 'g', 'g_hat', 'v_c', 'omega_c',
    'v_c_dot', 'omega_c_dot', 's3', 's4', 'tau_r', 'tau_l', 'dv', 'domega', 'r_v', 'r_omega',
)
SIGNAL_UNITS: Dict[str, str] = {
    't': 's', 'x': 'm', 'y': 'm', 'theta': 'rad', 'v': 'm/s', 'omega': 'rad/s',
    'phi_r': 'rad', 'phi_l': 'rad', 'x_r': 'm', 'y_r': 'm', 'theta_r': 'rad', 'v_r': 'm/s',
    'omega_r': 'rad/s', 'x_e': 'm', 'y_e': 'm', 'theta_e': 'rad', 's1': 'rad/s', 's2': 'm',
    's2_dot': 'm/s', 'g': 'm/s', 'g_hat': 'm/s', 'v_c': 'm/s', 'omega_c': 'rad/s',
    'v_c_dot': 'm/s^2', 'omega_c_dot': 'rad/s^2', 's3': 'm/s', 's4': 'rad/s', 'tau_r': 'N*m',
    'tau_l': 'N*m', 'dv': 'm/s', 'domega': 'rad/s', 'r_v': 'N', 'r_omega': 'N*m',
}


@dataclasses.dataclass
class SimResult:
    """Time series of one closed-loop run: ``result['x_e']`` or ``result.x_e`` (arrays)."""

    data: Dict[str, np.ndarray]
    config: Config
    trajectory: str
    reference: str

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
    def disturbance_window(self) -> Tuple[float, float]:
        """(start, end) of the injected disturbance [s] (inf, inf when none)."""
        return self.config.disturbance.window()

    def metrics(self, threshold: Optional[float] = None) -> Dict[str, Any]:
        """Table 1 metrics of this run (see :mod:`fsmc_ros.core.metrics`)."""
        from fsmc_ros.core.metrics import compute_metrics
        thr = self.config.scenario.threshold if threshold is None else threshold
        return compute_metrics(self.data, self.disturbance_window, thr)


def step_count(duration: float, dt: float) -> int:
    """Return the number of control steps in a run of ``duration`` [s] at ``dt`` [s]."""
    return int(round(duration / dt))


def closed_loop(kin: KinematicController, dyn: DynamicController, plant: Plant, dist: Any,
                noise: Any, refs: Any, n: int, dt: float) -> Iterator[Tuple[Any, ...]]:
    """
    Advance the loop over steps 0..n and yield each step's signals in :data:`SIGNALS` order.

    The one step sequence of the offline runs, single (floats) and batch (arrays): at
    t_k = k dt the controllers see the measured state, then the plant integrates over
    [t_k, t_k + dt] with the torques held. ``refs`` holds the reference over the steps.
    """
    ref_lists = [a.tolist() for a in refs[:5]]
    kin_step, dyn_step, plant_step = kin.step, dyn.step, plant.step
    for k in range(n + 1):
        t = k * dt
        x, y, theta, v, omega, phi_r, phi_l = plant.state
        if noise.enabled:
            nx, ny, nth = noise.sample()
            x, y, theta = x + nx, y + ny, theta + nth
        x_r, y_r, th_r = ref_lists[0][k], ref_lists[1][k], ref_lists[2][k]
        v_r, w_r = ref_lists[3][k], ref_lists[4][k]
        ko = kin_step(t, dt, x, y, theta, v, omega, x_r, y_r, th_r, v_r, w_r)
        do = dyn_step(t, dt, ko[0], ko[1], v, omega)
        d = dist(t)
        yield (t, x, y, theta, v, omega, phi_r, phi_l, x_r, y_r, th_r, v_r, w_r,
               ko[2], ko[3], ko[4], ko[5], ko[6], ko[7], ko[8], ko[9], ko[0], ko[1],
               do[4], do[5], do[2], do[3], do[0], do[1], d[0], d[1], d[2], d[3])
        if k < n:
            plant_step(t, dt, do[0], do[1])


def _measurement_noise(plant: PlantParams, steps: int) -> Tuple[bool, np.ndarray]:
    """Whether odometry noise is on and its standard normal draws, (steps, 3) (one per step)."""
    noise = OdometryNoise(plant)
    if not noise.enabled:
        return False, np.zeros((0, 3))
    # The stream of OdometryNoise.sample: three draws per step, in order.
    return True, noise._rng.standard_normal((steps, 3))


def simulate(config: Config = Config(), trajectory: Optional[Trajectory] = None) -> SimResult:
    """Run the closed loop of ``config`` (scenario, gains, plant, disturbances), compiled."""
    from fsmc_ros.core import kernel
    sc = config.scenario
    traj = trajectory if trajectory is not None else trajectory_from_scenario(sc)
    dt = sc.dt
    n = step_count(sc.duration, dt)
    dist = Disturbance(config.disturbance)
    plant = Plant(config.robot, config.plant, dist)
    noise_on, noise = _measurement_noise(config.plant, n + 1)
    x0 = np.array([traj.initial_pose(sc.initial_error)], dtype=float)
    times = np.arange(n + 1) * dt
    refs = np.array(traj.evaluate(times)[:5], dtype=float)
    table, omegas, phases, start, end = dist.tables
    out = np.empty((1, len(SIGNALS), n + 1))
    kernel.run_serial(
        out, np.arange(len(SIGNALS)), refs, x0, np.array([noise_on]), noise[None],
        np.array([plant_noise_xy(config)]), np.array([plant_noise_theta(config)]),
        *kernel.model_arguments(config, FuzzyGain(config.fuzzy)),
        np.array([plant.mass], dtype=float), np.array([plant.inertia], dtype=float),
        plant.substeps, np.array([table], dtype=float), np.array([omegas], dtype=float),
        np.array([phases], dtype=float), np.array([start]), np.array([end]), n, dt)
    data = {name: out[0, i] for i, name in enumerate(SIGNALS)}
    return SimResult(data, config, traj.name, traj.form)


def plant_noise_xy(config: Config) -> float:
    """Std of the odometry position noise [m]."""
    return float(config.plant.odom_noise_xy)


def plant_noise_theta(config: Config) -> float:
    """Std of the odometry heading noise [rad]."""
    return float(config.plant.odom_noise_theta)


def simulate_interpreted(config: Config = Config(),
                         trajectory: Optional[Trajectory] = None) -> SimResult:
    """
    :func:`simulate` through the interpreted classes (:func:`closed_loop`), step by step.

    The same source as the compiled loop, run by Python: the reference of the tests and of
    ``fsmc bench``.
    """
    sc = config.scenario
    traj = trajectory if trajectory is not None else trajectory_from_scenario(sc)
    dt = sc.dt
    n = step_count(sc.duration, dt)
    kin = KinematicController(config.kinematic, config.fuzzy, config.limits, config.robot)
    dyn = DynamicController(config.dynamic, config.robot)
    dist = Disturbance(config.disturbance)
    plant = Plant(config.robot, config.plant, dist)
    noise = OdometryNoise(config.plant)
    plant.reset(*traj.initial_pose(sc.initial_error))
    times = np.arange(n + 1) * dt
    rows = list(closed_loop(kin, dyn, plant, dist, noise, traj.evaluate(times), n, dt))
    table = np.array(rows, dtype=float)
    data = {name: table[:, i].copy() for i, name in enumerate(SIGNALS)}
    return SimResult(data, config, traj.name, traj.form)
