# The four-wheel skid steer of config/robots/skid_steer.xml (50 kg, 0.165 m wheels, 0.555 m
# track: the 50 kg outdoor class) on MuJoCo physics at 1 kHz, driven as a velocity base:
# /cmd_vel -> the base's speed limiter and one step of delay -> each side's wheel velocity
# servos (PI, 40 N*m) -> tyres on ground of friction 0.7. The controller knows the geometry
# only (robot.*); how the robot skids is the contact's (doc/physics.md). It reports its
# true pose (a localisation or the simulator's ground truth). Payload, friction and slope:
#   fsmc sim --config config/mujoco_skid_steer.yaml -p physics.payload_mass:=15 \
#     -p physics.friction:=0.5 -p physics.slope:=0.07
/**:
  ros__parameters:
    robot:
      mass: 50.0  # [kg]
      wheel_radius: 0.165  # [m]
      half_track: 0.2775  # [m]
    kinematic:
      law: offset_ism
      ism_offset: 0.5  # controlled point ahead of the axle [m]
      ism_k: 1.5  # reaching gain [1/s]
      ism_lambda: 0.5  # integral gain [1/s]
      ism_d_max: 0.3  # bound of the integral action [m/s]
      ism_psi_tau: 8.0  # heading-offset estimate time constant [s]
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
      model: mujoco
      mjcf: robots/skid_steer.xml
      left_wheel_joints: [front_left_wheel_joint, rear_left_wheel_joint]
      right_wheel_joints: [front_right_wheel_joint, rear_right_wheel_joint]
      actuation: velocity
    physics:
      timestep: 0.001  # [s]
      friction: 0.7  # tyres on dry ground
      servo_kp: 400.0  # wheel servo, integral gain [N*m/rad]
      servo_kv: 40.0  # proportional gain on wheel speed [N*m*s/rad]
      servo_torque_max: 40.0  # [N*m]
    base:
      v_max: 1.0  # the driver's speed limiter [m/s]
      accel_v_max: 1.0  # [m/s^2]
      jerk_v_max: 50.0  # [m/s^3]
      omega_max: 1.5  # [rad/s]
      accel_omega_max: 3.0  # [rad/s^2]
      jerk_omega_max: 150.0  # [rad/s^3]
      delay_steps: 1  # [odometry steps]
      odometry: truth
    disturbance:
      dv: {amplitude: 0.1, start: 30.0, end: 32.0}  # added to the wheels' command [m/s]
      domega: {amplitude: 0.3, start: 30.0, end: 32.0}  # [rad/s]
      r_v: {shape: none}
      r_omega: {shape: none}
    path:
      observer_tau: 0.5  # arrival: velocity disturbance observer [s]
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
