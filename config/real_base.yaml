# Parameters for running trajectory_generator + kinematic_controller against a real
# differential-drive base (its driver or diff_drive_controller takes /cmd_vel, publishes
# /odom). Load after paper.yaml, or alone (values not set keep the paper's):
#   ros2 run fsmc_ros kinematic_controller --ros-args --params-file config/real_base.yaml \
#     -r /odom:=/diff_drive_controller/odom -r /cmd_vel:=/diff_drive_controller/cmd_vel
# The paper's gains (k = 30, alpha = beta = 50) assume a 1 kHz loop with no delay; at the
# 20-100 Hz of a real base they are lowered here. Limits are those of a small indoor base:
# adjust them to yours. The dynamic controller is only for torque-controlled bases.
/**:
  ros__parameters:
    kinematic:
      law: paper
      k: 3.0  # exponential reaching gain [1/s]
      alpha: 4.0  # GFTSM linear gain [1/s]
      beta: 2.0  # GFTSM terminal gain [rad^(1-q/p)/s]
      k1: 5.0  # adaptation gain of G_hat [1/s]
      g_hat_max: 0.3  # switching gain clamp [m/s]
    limits:
      v_max: 0.5  # |v_c| [m/s]
      omega_max: 1.5  # |omega_c| [rad/s]
      accel_v_max: 1.0  # [m/s^2]
      accel_omega_max: 3.0  # [rad/s^2]
      wheel_speed_max: 20.0  # wheel angular speed, scales v and omega together [rad/s]
    dynamic:
      tau_max: 2.0  # wheel torque limit [N*m]
    scenario:
      trajectory: circle
      reference: consistent  # the heading and velocities of the path itself
      v_r: 0.3  # [m/s]
      omega_r: 0.3  # [rad/s]: a 1 m circle
      duration: 60.0  # the generator stops after this; the watchdog then stops the base [s]
      dt: 0.02  # first control step before two /odom stamps exist [s]

kinematic_controller:
  ros__parameters:
    mode: realtime
    use_stamped_cmd_vel: true  # Jazzy diff_drive_controller: TwistStamped; Nav2-style: false
    odom_timeout: 0.25  # no /odom for this long: zero command [s]
    reference_timeout: 0.25  # no /reference for this long: zero command [s]
    frame_id: base_link

trajectory_generator:
  ros__parameters:
    mode: realtime
    rate: 50.0  # [Hz]
    start_time: 0.0  # start when the node starts

dynamic_controller:
  ros__parameters:
    mode: realtime
    use_stamped_cmd_vel: true
    cmd_vel_timeout: 0.25  # [s]
    odom_timeout: 0.25  # [s]
