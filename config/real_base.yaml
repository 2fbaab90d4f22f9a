# A small indoor velocity-controlled base at 50 Hz: trajectory_generator +
# kinematic_controller against its driver or diff_drive_controller (takes /cmd_vel,
# publishes /odom). `fsmc sim --config config/real_base.yaml` simulates exactly this:
# plant.model velocity = the base's own speed limiter, a one-step command delay, a 50 ms
# wheel-speed lag and 1024-tick encoders (doc/real_bases.md). On a robot:
#   ros2 run fsmc_ros kinematic_controller --ros-args --params-file config/real_base.yaml \
#     -r /odom:=/diff_drive_controller/odom -r /cmd_vel:=/diff_drive_controller/cmd_vel
# The paper's gains (k = 30, alpha = beta = 50) assume a 1 kHz loop with no delay; these are
# chosen for 20-100 Hz with up to 3 steps of delay and lag (doc/real_bases.md: the discrete
# stability bound of each gain). Limits are those of a small indoor base: adjust them to
# yours, and the controller's limits to at most the base's. References faster or more
# curved than the limits allow are re-timed (scenario.time_scale: auto).
/**:
  ros__parameters:
    robot:
      wheel_radius: 0.05  # [m]
      half_track: 0.15  # [m]
    kinematic:
      law: offset_ism  # integral sliding mode on an offset point (doc/offset_ism.md)
      ism_offset: 0.3  # controlled point ahead of the axle [m]
      ism_k: 1.5  # reaching gain [1/s]
      ism_lambda: 0.5  # integral gain [1/s]
      ism_d_max: 0.3  # bound of the integral action [m/s]
      ism_psi_tau: 8.0  # heading-offset estimate time constant [s]
      k: 1.5  # exponential reaching gain [1/s]
      alpha: 2.0  # GFTSM linear gain [1/s]
      beta: 1.0  # GFTSM terminal gain [rad^(1-q/p)/s]
      k1: 1.0  # adaptation gain of G_hat [1/s]
      g_hat_max: 0.05  # switching gain clamp [m/s]
      delta: 0.1  # boundary layer [m]
      k_phi: 2.0  # lateral gain of the coupled surface [s/m^2]
      k_x: 1.0  # kanayama [1/s]
      k_y: 4.0  # kanayama [1/m^2]
      k_theta: 3.0  # kanayama [1/m]
    limits:
      v_max: 0.5  # |v_c| [m/s]
      omega_max: 1.5  # |omega_c| [rad/s]
      accel_v_max: 1.0  # [m/s^2]
      accel_omega_max: 3.0  # [rad/s^2]
      wheel_speed_max: 20.0  # wheel angular speed, scales v and omega together [rad/s]
    plant:
      model: velocity
      substeps: 4  # internal steps per odometry step (resolution of base.delay) [-]
    base:
      v_max: 0.5  # the base's own speed limiter (diff_drive linear.x.*) [m/s]
      accel_v_max: 1.0  # [m/s^2]
      jerk_v_max: 50.0  # [m/s^3]
      omega_max: 1.5  # (angular.z.*) [rad/s]
      accel_omega_max: 3.0  # [rad/s^2]
      jerk_omega_max: 150.0  # [rad/s^3]
      delay_steps: 1  # command delay [odometry steps]
      wheel_time_constant: 0.05  # wheel-speed lag [s]
      encoder_ticks_per_rev: 1024
    disturbance:
      dv: {amplitude: 0.1, start: 30.0, end: 32.0}  # velocity disturbance [m/s]
      domega: {amplitude: 0.3, start: 30.0, end: 32.0}  # [rad/s]
      r_v: {shape: none}  # torque-model disturbances: no meaning for a velocity base
      r_omega: {shape: none}
    path:
      observer_tau: 0.5  # arrival: velocity disturbance observer (biases, deadband) [s]
    scenario:
      trajectory: circle
      reference: consistent  # the heading and velocities of the path itself
      v_r: 0.3  # [m/s]
      omega_r: 0.3  # [rad/s]: a 1 m circle
      duration: 60.0  # the generator stops after this; the watchdog then stops the base [s]
      dt: 0.02  # odometry period = control step [s]
      time_scale: auto  # re-time references faster than time_scale_margin x the limits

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
