# The paper's circle driven clockwise (omega_r = -2 rad/s) with its consistent heading:
# shows the known limitation of the paper's law (no convergence for omega_r < 0).
# Usage: fsmc sim --config config/clockwise.yaml
/**:
  ros__parameters:
    scenario:
      reference: consistent
      omega_r: -2.0
