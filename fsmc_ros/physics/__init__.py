"""
Physics in the loop: ``plant.model: mujoco`` (DESIGN.md section 7, doc/physics.md).

A real engine (MuJoCo, the ``mujoco`` package) as a plant beside the package's own models,
so that laws, arrival, identification and tuning are checked against contact and friction.
This room imports ``mujoco`` and :mod:`fsmc_ros.core`, never ROS; ``core`` never imports it.

- :mod:`.model`: the MJCF, edited (actuators, payload, friction, slope) and compiled;
- :mod:`.plant`: :class:`~.plant.MujocoPlant`, the interfaces of the torque plant and of
  the velocity base;
- :mod:`.simulation`: :func:`~.simulation.simulate` and :func:`~.simulation.simulate_path`
  for every plant model (the package's own go to :mod:`fsmc_ros.core`).
"""
