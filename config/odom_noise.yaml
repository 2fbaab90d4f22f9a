# The paper's scenario with 1 mm / 1 mrad odometry noise (one Gaussian draw per step):
# the chattering comparison under noise, e.g. fsmc compare --config config/odom_noise.yaml
/**:
  ros__parameters:
    plant:
      odom_noise_xy: 0.001  # [m]
      odom_noise_theta: 0.001  # [rad]
