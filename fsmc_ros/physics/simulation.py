"""
Offline runs on any plant model: ``plant.model: mujoco`` here, the others in ``core``.

The closed loop is the core's own (:func:`fsmc_ros.core.simulation.model_loop`, the same
step sequence as the node graph in lockstep) with a :class:`~fsmc_ros.physics.plant.
MujocoPlant` in place of the model: the controllers run interpreted, the physics inside
the engine.
"""

from __future__ import annotations

from typing import Any

from fsmc_ros.core.disturbance import Disturbance
from fsmc_ros.core.params import Config
from fsmc_ros.core.path import PathReference
from fsmc_ros.core.path_sim import PathRun, simulate_path as core_simulate_path
from fsmc_ros.core.simulation import simulate as core_simulate
from fsmc_ros.core.simulation import SimResult, simulate_interpreted
from fsmc_ros.core.trajectory import Trajectory


def make_plant(config: Config) -> Any:
    """
    Build the MuJoCo plant of ``config`` with its disturbances (a ``MujocoPlant``).

    MuJoCo is imported here, not with the module: a run on another plant model (a first
    ``fsmc sim``) does not load the engine (0.18 s of the CLI's start on the 2-core VM).
    """
    from fsmc_ros.physics.plant import MujocoPlant
    return MujocoPlant(config, Disturbance(config.disturbance))


def simulate(config: Config, trajectory: Trajectory | None = None,
             engine: str | None = None) -> SimResult:
    """
    Run the closed loop of ``config`` on its plant model.

    ``plant.model: mujoco``: on physics (``SimResult.engine`` 'physics'); otherwise
    :func:`fsmc_ros.core.simulation.simulate` with ``engine``.
    """
    if config.plant.model != 'mujoco':
        return core_simulate(config, trajectory, engine)
    return simulate_interpreted(config, trajectory, plant=make_plant(config))


def simulate_path(config: Config, reference: PathReference, duration: float | None = None,
                  initial_error: tuple[float, float, float] = (0.0, 0.0, 0.0),
                  **kwargs: Any) -> PathRun:
    """Follow a path on ``config``'s plant model (:func:`fsmc_ros.core.path_sim.simulate_path`)."""
    plant = make_plant(config) if config.plant.model == 'mujoco' else None
    return core_simulate_path(config, reference, duration, initial_error, plant=plant, **kwargs)
