# A four-wheel skid-steer base of 44 kg (wheel radius 0.165 m, track 0.56 m) at 50 Hz, the
# class of issue 22: it turns at 60 % of the rate its wheel speeds command (track
# expansion), slides sideways while turning (centre of rotation 0.2 m ahead of the axle:
# heading and path keep an angle of about 0.2 rad on the 1 m circle), sticks below a
# 0.05 rad/s turn command, is pulled by a 0.02 rad/s turn bias, and reports its true pose
# (a localisation or a simulator's ground truth: a skid steer's wheel odometry is useless
# for turning). robot.* is what the controller believes: the geometry, not the slide.
#   ros2 run fsmc_ros kinematic_controller --ros-args --params-file config/skid_base.yaml \
#     -r /odom:=/diff_drive_controller/odom -r /cmd_vel:=/diff_drive_controller/cmd_vel
# The law is offset_ism (doc/offset_ism.md): its point is 0.5 m ahead of the axle, more than
# the centre-of-rotation offset, as its derivation needs.
/**:
  ros__parameters:
    robot:
      mass: 44.0  # [kg]
      wheel_radius: 0.165  # [m]
      half_track: 0.28  # [m]
    kinematic:
      law: offset_ism
      ism_offset: 0.5  # controlled point ahead of the axle [m]
      ism_k: 1.5  # reaching gain [1/s]
      ism_lambda: 0.5  # integral gain [1/s]
      ism_d_max: 0.3  # bound of the integral action [m/s]
      ism_psi_tau: 8.0  # heading-offset estimate time constant [s]
      ism_turn_damping: 0.3  # damps a turn that sticks and slips (doc/offset_ism.md) [s]
      ism_turn_filter: 0.1  # its derivative's filter [s]
      k: 1.5  # coupled, paper [1/s]
      alpha: 2.0  # [1/s]
      beta: 1.0  # [rad^(1-q/p)/s]
      k1: 1.0  # adaptation gain of G_hat [1/s]
      g_hat_max: 0.05  # switching gain clamp [m/s]
      delta: 0.1  # boundary layer [m]
      k_phi: 2.0  # coupled [s/m^2]
      k_x: 1.0  # kanayama [1/s]
      k_y: 4.0  # kanayama [1/m^2]
      k_theta: 3.0  # kanayama [1/m]
    limits:
      v_max: 1.0  # [m/s]
      omega_max: 1.5  # [rad/s]
      accel_v_max: 1.0  # [m/s^2]
      accel_omega_max: 3.0  # [rad/s^2]
      wheel_speed_max: 10.0  # [rad/s]
    plant:
      model: velocity
      substeps: 4
    base:
      v_max: 1.0  # [m/s]
      accel_v_max: 1.0  # [m/s^2]
      jerk_v_max: 50.0  # [m/s^3]
      omega_max: 1.5  # [rad/s]
      accel_omega_max: 3.0  # [rad/s^2]
      jerk_omega_max: 150.0  # [rad/s^3]
      delay_steps: 1  # [odometry steps]
      wheel_time_constant: 0.1  # heavier wheels and tracks than real_base [s]
      v_gain: 0.95  # ground speed / wheel speed
      omega_gain: 0.6  # turn rate / commanded (wheel_separation_multiplier 1.67)
      icr_offset: 0.2  # centre of rotation ahead of the axle [m]
      omega_stiction: 0.05  # turn deadband [rad/s]
      omega_bias: 0.02  # a pulling side [rad/s]
      odometry: truth
    disturbance:
      dv: {amplitude: 0.1, start: 30.0, end: 32.0}  # [m/s]
      domega: {amplitude: 0.3, start: 30.0, end: 32.0}  # [rad/s]
      r_v: {shape: none}
      r_omega: {shape: none}
    path:
      observer_tau: 0.5  # arrival: velocity disturbance observer (biases, deadband) [s]
      goal_omega_tolerance: 0.25  # at rest at the goal: turning slower than this [rad/s]
    scenario:
      trajectory: circle
      reference: consistent
      v_r: 0.3  # [m/s]
      omega_r: 0.3  # [rad/s]: a 1 m circle
      duration: 60.0  # [s]
      dt: 0.02  # odometry period = control step [s]
      time_scale: auto

kinematic_controller:
  ros__parameters:
    mode: realtime
    use_stamped_cmd_vel: true
    odom_timeout: 0.25  # [s]
    reference_timeout: 0.25  # [s]
    frame_id: base_link

trajectory_generator:
  ros__parameters:
    mode: realtime
    rate: 50.0  # [Hz]
    start_time: 0.0
