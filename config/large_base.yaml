# A larger, faster velocity-controlled base: 1.5 m/s, 20 Hz odometry, 40 ms command delay,
# a 50 ms wheel-speed lag, 2048-tick encoders on 0.1 m wheels. Same laws and gains as
# config/real_base.yaml (chosen for 20-100 Hz with the delay and lag: doc/real_bases.md).
#   fsmc sim --config config/large_base.yaml --trajectory sine
/**:
  ros__parameters:
    robot:
      wheel_radius: 0.1  # [m]
      half_track: 0.25  # [m]
    kinematic:
      law: offset_ism  # integral sliding mode on an offset point (doc/offset_ism.md)
      ism_offset: 0.3  # controlled point ahead of the axle [m]
      ism_k: 1.5  # reaching gain [1/s]
      ism_lambda: 0.5  # integral gain [1/s]
      ism_d_max: 0.3  # bound of the integral action [m/s]
      ism_psi_tau: 8.0  # heading-offset estimate time constant [s]
      k: 1.5  # [1/s]
      alpha: 2.0  # [1/s]
      beta: 1.0  # [rad^(1-q/p)/s]
      k1: 1.0  # [1/s]
      g_hat_max: 0.05  # [m/s]
      delta: 0.1  # [m]
      k_phi: 1.0  # [s/m^2]
      k_x: 1.0  # kanayama [1/s]
      k_y: 2.0  # kanayama [1/m^2]
      k_theta: 2.0  # kanayama [1/m]
    limits:
      v_max: 1.5  # [m/s]
      omega_max: 2.0  # [rad/s]
      accel_v_max: 1.5  # [m/s^2]
      accel_omega_max: 3.0  # [rad/s^2]
      wheel_speed_max: 20.0  # [rad/s]
    plant:
      model: velocity
      substeps: 10  # 5 ms internal steps: the 40 ms delay is exact
    base:
      v_max: 1.5  # [m/s]
      accel_v_max: 1.5  # [m/s^2]
      jerk_v_max: 30.0  # [m/s^3]
      omega_max: 2.0  # [rad/s]
      accel_omega_max: 3.0  # [rad/s^2]
      jerk_omega_max: 60.0  # [rad/s^3]
      delay: 0.04  # command delay [s]
      wheel_time_constant: 0.05  # [s]
      encoder_ticks_per_rev: 2048
    disturbance:
      dv: {amplitude: 0.2, start: 30.0, end: 32.0}  # [m/s]
      domega: {amplitude: 0.3, start: 30.0, end: 32.0}  # [rad/s]
      r_v: {shape: none}
      r_omega: {shape: none}
    path:
      observer_tau: 0.5  # arrival: velocity disturbance observer (biases, deadband) [s]
    scenario:
      trajectory: circle
      reference: consistent
      v_r: 1.0  # [m/s]
      omega_r: 0.5  # [rad/s]: a 2 m circle
      duration: 60.0  # [s]
      dt: 0.05  # 20 Hz odometry [s]
      time_scale: auto
      # 90 ms of delay and lag: tight curves (the sine's 0.25 m radius) are driven at
      # half the limits, or the lateral error exceeds 5 cm at their apex.
      time_scale_margin: 0.5
