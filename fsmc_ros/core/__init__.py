"""Pure numpy core: trajectories, fuzzy system, control laws, plant, metrics, simulation."""
