# Parameters of the paper's Sec. 5 scenario (the default of every fsmc command and node).
# Robot m = 4 kg, I = 3 kg m^2, R_a = 0.03 m, L = 0.15 m; p = 10, q = 9, k = 30, k1 = 250,
# alpha = beta = 50, delta = 0.08; epsilon = 80, mu = 30, delta_d = 0.95; disturbances on
# 4 < t < 5 s (eq. 58-59). fuzzy.* and kinematic.g_hat_max are not given by the paper:
# see the README. A ROS 2 parameter file: ros2 run fsmc_ros <node> --ros-args --params-file.
/**:
  ros__parameters:
    robot:
      mass: 4.0  # robot mass m [kg], (0, 1e+06]
      inertia: 3.0  # moment of inertia I about the vertical axis [kg*m^2], (0, 1e+06]
      wheel_radius: 0.03  # wheel radius R_a [m], (0, 1e+06]
      half_track: 0.15  # half the distance between the wheels, L [m], (0, 1e+06]
    kinematic:
      law: paper  # kinematic law, one of paper, coupled, kanayama, smc_sign, offset_ism
      p: 10.0  # denominator p of the terminal power q/p (p > q), (0, 1e+06]
      q: 9.0  # numerator q of the terminal power q/p (q < p), (0, 1e+06]
      alpha: 50.0  # GFTSM linear gain alpha [1/s], (0, 1e+06]
      beta: 50.0  # GFTSM terminal gain beta [rad^(1-q/p)/s], (0, 1e+06]
      k: 30.0  # exponential reaching gain k of the linear law [1/s], (0, 1e+06]
      k1: 250.0  # adaptation gain k1 of G_hat, eq. (35) [1/s], [0, 1e+06]
      delta: 0.08  # boundary layer delta of s2/(|s2|+delta) [m], (0, 1e+06]
      g_hat_max: 2.0  # upper clamp of the switching gain G_hat [m/s], [0, 1e+06]
      g_hat_init: 0.0  # initial switching gain G_hat(0) [m/s], [0, 1e+06]
      k_x: 10.0  # kanayama: longitudinal gain K_x [1/s], (0, 1e+06]
      k_y: 25.0  # kanayama: lateral gain K_y [1/m^2], (0, 1e+06]
      k_theta: 10.0  # kanayama: heading gain K_theta [1/m], (0, 1e+06]
      smc_gain_v: 1.5  # smc_sign: switching gain on v [m/s], [0, 1e+06]
      smc_gain_omega: 2.5  # smc_sign: switching gain on omega [rad/s], [0, 1e+06]
      k_phi: 4.0  # coupled, smc_sign: lateral gain of the surface theta_e + arctan(k_phi v_r y_e) [s/m^2], (0, 1e+06]
      den_min: 0.2  # coupled, smc_sign: lower bound of the divisor 1 + x_e dphi/dy_e of omega_c, (0, 1]
      ism_offset: 0.3  # offset_ism: distance b of the controlled point ahead of the axle (more than the base's centre-of-rotation offset) [m], (0, 10]
      ism_k: 1.5  # offset_ism: reaching gain K of the integral sliding surfaces [1/s], (0, 1e+06]
      ism_lambda: 0.5  # offset_ism: integral gain lambda of sigma = e + lambda integral(e) [1/s], [0, 1e+06]
      ism_d_max: 0.3  # offset_ism: bound of the integral action K lambda integral(e) on each axis (anti-windup) [m/s], [0, 1e+06]
      ism_psi_tau: 8.0  # offset_ism: time constant of the heading-offset estimate psi_hat (0: no estimate) [s], [0, 1e+06]
      ism_psi_max: 0.5  # offset_ism: bound of |psi_hat| [rad], [0, 1.5]
      ism_turn_damping: 0.0  # offset_ism: turn damping tau_a, the turn command's feedback -tau_a d(omega)/dt of the measured turn acceleration (damps the windup of a base whose turn sticks and slips; 0: none) [s], [0, 10]
      ism_turn_filter: 0.05  # offset_ism: time constant of the filtered derivative of the measured turn rate (ism_turn_damping; 0: the raw difference) [s], [0, 10]
    fuzzy:
      s2_range: 1.0  # half-width of the s2 universe [-r, r] [m], (0, 1e+06]
      s2_dot_range: 4.0  # half-width of the s2_dot universe [m/s], (0, 1e+06]
      g_range: 1.0  # half-width of the output G universe [m/s], (0, 1e+06]
      universe_points: 201  # samples of each universe (4n+1), [21, 2001]
      surface_points: 401  # control-surface nodes per input axis (4n+1), [21, 1001]
    dynamic:
      epsilon_v: 80.0  # switching gain epsilon_1 on s3 = v_c - v [m/s^2], [0, 1e+06]
      epsilon_omega: 80.0  # switching gain epsilon_2 on s4 = omega_c - omega [rad/s^2], [0, 1e+06]
      mu_v: 30.0  # proportional gain mu_1 on s3 [1/s], (0, 1e+06]
      mu_omega: 30.0  # proportional gain mu_2 on s4 [1/s], (0, 1e+06]
      delta_v: 0.95  # boundary layer delta_1 on s3 [m/s], (0, 1e+06]
      delta_omega: 0.95  # boundary layer delta_2 on s4 [rad/s], (0, 1e+06]
      derivative_time_constant: 0.005  # time constant of the low-pass filter on the derivative of V_c [s], [0, 1e+06]
      tau_max: .inf  # wheel torque limit |tau| (inf: none) [N*m], (0, inf]
    limits:
      v_max: .inf  # linear velocity limit |v_c| [m/s], (0, inf]
      omega_max: .inf  # angular velocity limit |omega_c| [rad/s], (0, inf]
      accel_v_max: .inf  # linear acceleration limit [m/s^2], (0, inf]
      accel_omega_max: .inf  # angular acceleration limit [rad/s^2], (0, inf]
      wheel_speed_max: .inf  # wheel angular speed limit (scales v and omega together) [rad/s], (0, inf]
    plant:
      model: torque  # plant model: torque (the paper's robot, eq. 3 and 40), velocity (a velocity-controlled base, base.*) or mujoco (a MuJoCo physics model, plant.mjcf and physics.*), one of torque, velocity, mujoco
      mass_scale: 1.0  # true mass / nominal mass (model mismatch), (0, 1e+06]
      inertia_scale: 1.0  # true inertia / nominal inertia, (0, 1e+06]
      substeps: 1  # RK4 sub-steps per control step (velocity model: also the resolution dt/substeps of base.delay), [1, 1000]
      odom_noise_xy: 0.0  # std of the position noise on odometry [m], [0, 1e+06]
      odom_noise_theta: 0.0  # std of the heading noise on odometry [rad], [0, 1e+06]
      noise_seed: 0  # seed of the odometry noise, [0, 2.14748e+09]
      mjcf: robots/paper_robot.xml  # mujoco: the robot and ground, an MJCF (or a URDF MuJoCo compiles); a relative path is looked up like a config file, text
      left_wheel_joints: [left_wheel_joint]  # mujoco: the hinge joints of the left wheels, one or more (as diff_drive_controller's left_wheel_names), text
      right_wheel_joints: [right_wheel_joint]  # mujoco: the hinge joints of the right wheels, one or more, text
      actuation: torque  # mujoco: what drives the wheels: torque (the dynamic controller's tau_R, tau_L on motor actuators, eq. 50-53) or velocity (/cmd_vel through base.* limits and delay to wheel velocity servos), one of torque, velocity
    base:
      v_max: .inf  # base speed limiter: |v| (diff_drive's linear.x.max_velocity) [m/s], (0, inf]
      accel_v_max: .inf  # base speed limiter: |dv/dt| (linear.x.max_acceleration) [m/s^2], (0, inf]
      jerk_v_max: .inf  # base speed limiter: |d2v/dt2| (linear.x.max_jerk) [m/s^3], (0, inf]
      omega_max: .inf  # base speed limiter: |omega| (angular.z.max_velocity) [rad/s], (0, inf]
      accel_omega_max: .inf  # base speed limiter: |d omega/dt| (angular.z.max_acceleration) [rad/s^2], (0, inf]
      jerk_omega_max: .inf  # base speed limiter: |d2 omega/dt2| (angular.z.max_jerk) [rad/s^3], (0, inf]
      delay_steps: 0  # command delay in whole control steps, [0, 100]
      delay: 0.0  # further command delay (rounded to dt / plant.substeps) [s], [0, 1]
      wheel_time_constant: 0.0  # time constant of the first-order wheel-speed lag (0: none) [s], [0, 10]
      slip_right: 0.0  # right wheel slip ratio: ground speed = (1 - slip) R w, [0, 0.9]
      slip_left: 0.0  # left wheel slip ratio, [0, 0.9]
      encoder_ticks_per_rev: 0  # encoder resolution of the odometry (0: exact wheel angles) [1/rev], [0, 1e+07]
      v_gain: 1.0  # ground speed over the speed the wheels command (tyre deflection, payload, floor), [0.1, 2]
      omega_gain: 1.0  # turn rate over the rate the wheel speeds command (skid steer: 0.3-1.0, the inverse of the track expansion factor), [0.1, 2]
      icr_offset: 0.0  # displacement of the instantaneous centre of rotation along the body x axis (skid steer): lateral velocity = -icr_offset omega [m], [-1, 1]
      omega_stiction: 0.0  # turn deadband: a wheel-speed differential commanding less than this turn rate does not turn the base (Coulomb friction moment of the tyres) [rad/s], [0, 2]
      v_bias: 0.0  # constant ground-speed bias (a slope) [m/s], [-1, 1]
      omega_bias: 0.0  # constant turn-rate bias (a pulling wheel) [rad/s], [-2, 2]
      odometry: encoders  # what /odom reports: encoders (the wheels' odometry, as diff_drive_controller's) or truth (a localisation or a simulator's ground truth), one of encoders, truth
      v_natural_frequency: 0.0  # natural frequency of a second-order response of the v axis (wheel-speed loop that overshoots, soft tyres), replacing its first-order lag (0: off) [rad/s], [0, 1000]
      v_damping: 1.0  # damping ratio of the second-order v response (< 1: overshoot and ringing), [0.01, 10]
      omega_natural_frequency: 0.0  # natural frequency of a second-order response of the omega axis, replacing its first-order lag (0: off) [rad/s], [0, 1000]
      omega_damping: 1.0  # damping ratio of the second-order omega response, [0.01, 10]
      omega_breakaway: 0.0  # turn breakaway (stick-slip): at rest in turn, the base does not turn until the wheels command more than this turn rate (0: off) [rad/s], [0, 2]
      omega_kinetic: 0.0  # turn resistance while slipping (<= omega_breakaway): the turn rate is the command less this until it sticks again [rad/s], [0, 2]
      omega_slip_time: 0.0  # time constant of the slip taking hold after a breakaway: the turn resistance falls from omega_breakaway to omega_kinetic with it (a chassis that breaks loose gradually; 0: at once) [s], [0, 10]
      drift_x: 0.0  # world-frame drift (a slope): velocity along the odom x axis, whatever the heading [m/s], [-1, 1]
      drift_y: 0.0  # world-frame drift: velocity along the odom y axis [m/s], [-1, 1]
      v_lag_per_turn: 0.0  # turn lag of v (skid steer: it speeds up more slowly while turning): the v axis runs 1 + this times |omega| slower, omega the turn rate its wheels are set to (its lag longer, its natural frequency lower; 0: off) [s/rad], [0, 10]
    physics:
      timestep: 0.001  # physics step (at least 500 Hz; scenario.dt must be a whole number of them) [s], [1e-05, 0.002]
      friction: 0.0  # sliding friction of the wheels and the floor (0: the MJCF's), [0, 5]
      payload_mass: 0.0  # mass of a payload fixed to base_link [kg], [0, 1000]
      payload_offset: [0.0, 0.0, 0.0]  # payload's centre of mass in base_link (x forward, y left, z up) [m], [-5, 5]
      slope: 0.0  # inclination of the ground (gravity tilted: the odom frame lies in the slope) [rad], [0, 0.6]
      slope_direction: 0.0  # direction in the odom frame in which the ground descends (0: +x) [rad], [-3.14159, 3.14159]
      motor_torque_max: 0.0  # torque actuation: the wheel motors' torque limit (0: none) [N*m], [0, 1e+06]
      servo_kp: 400.0  # velocity actuation: wheel servo gain on the integrated speed error (a PI loop on wheel speed: kp is its integral gain) [N*m/rad], (0, 1e+06]
      servo_kv: 40.0  # velocity actuation: wheel servo gain on the wheel speed [N*m*s/rad], [0, 1e+06]
      servo_torque_max: 40.0  # velocity actuation: wheel servo torque limit [N*m], (0, 1e+06]
    disturbance:
      dv:
        shape: sine  # shape [m/s], one of none, sine, step, noise
        amplitude: 1.0  # amplitude (sine, step) or RMS (noise), in the unit of the channel [m/s], [-1e+06, 1e+06]
        start: 4.0  # window start (exclusive) [s], [0, 1e+06]
        end: 5.0  # window end (exclusive; inf for always) [s], [0, inf]
        frequency: 1.0  # sine: angular frequency [rad/s], [0, 1e+06]
        phase: -3.141592653589793  # sine: phase, A sin(f t + phase) [rad], [-1e+06, 1e+06]
        bandwidth: 5.0  # noise: highest frequency [Hz], (0, 1e+06]
        seed: 0  # noise: random seed [m/s], [0, 2.14748e+09]
      domega:
        shape: sine  # shape [rad/s], one of none, sine, step, noise
        amplitude: 2.0  # amplitude (sine, step) or RMS (noise), in the unit of the channel [rad/s], [-1e+06, 1e+06]
        start: 4.0  # window start (exclusive) [s], [0, 1e+06]
        end: 5.0  # window end (exclusive; inf for always) [s], [0, inf]
        frequency: 1.0  # sine: angular frequency [rad/s], [0, 1e+06]
        phase: -3.141592653589793  # sine: phase, A sin(f t + phase) [rad], [-1e+06, 1e+06]
        bandwidth: 5.0  # noise: highest frequency [Hz], (0, 1e+06]
        seed: 0  # noise: random seed [rad/s], [0, 2.14748e+09]
      r_v:
        shape: sine  # shape [N], one of none, sine, step, noise
        amplitude: 2.5  # amplitude (sine, step) or RMS (noise), in the unit of the channel [N], [-1e+06, 1e+06]
        start: 4.0  # window start (exclusive) [s], [0, 1e+06]
        end: 5.0  # window end (exclusive; inf for always) [s], [0, inf]
        frequency: 1.0  # sine: angular frequency [rad/s], [0, 1e+06]
        phase: -3.141592653589793  # sine: phase, A sin(f t + phase) [rad], [-1e+06, 1e+06]
        bandwidth: 5.0  # noise: highest frequency [Hz], (0, 1e+06]
        seed: 0  # noise: random seed [N], [0, 2.14748e+09]
      r_omega:
        shape: sine  # shape [N*m], one of none, sine, step, noise
        amplitude: 1.5  # amplitude (sine, step) or RMS (noise), in the unit of the channel [N*m], [-1e+06, 1e+06]
        start: 4.0  # window start (exclusive) [s], [0, 1e+06]
        end: 5.0  # window end (exclusive; inf for always) [s], [0, inf]
        frequency: 1.0  # sine: angular frequency [rad/s], [0, 1e+06]
        phase: -3.141592653589793  # sine: phase, A sin(f t + phase) [rad], [-1e+06, 1e+06]
        bandwidth: 5.0  # noise: highest frequency [Hz], (0, 1e+06]
        seed: 0  # noise: random seed [N*m], [0, 2.14748e+09]
    scenario:
      trajectory: circle  # reference trajectory, one of circle, sine, specific, figure8, line
      reference: paper  # reference form: paper (theta_r = omega_r t) or consistent, one of paper, consistent
      duration: 10.0  # simulated duration [s], (0, 1e+06]
      dt: 0.001  # control step [s], (0, 1]
      initial_error: auto  # initial error (x_r - x, y_r - y, theta_r - theta) at t = 0, world frame; auto: the paper's Sec. 5, (2, 1, pi/6), and (3, 2, pi/6) for specific [m, m, rad], auto or [-1000, 1000]
      threshold: 0.05  # position-error threshold of the convergence time [m], (0, 1e+06]
      v_r: 2.0  # reference linear velocity of the paper references [m/s], [0, 100]
      omega_r: 2.0  # reference angular velocity of the paper references [rad/s], [-100, 100]
      time_scale: auto  # slow the reference down by this factor (same path, t -> t / time_scale); auto: the smallest >= 1 that keeps it within time_scale_margin of the limits, auto or (0, 1000]
      time_scale_margin: 0.8  # share of the velocity, wheel-speed and acceleration limits an auto-timed reference may use, (0, 1]
      anchor: origin  # where an analytic trajectory starts: origin (its equations as written, the paper) or start_pose (moved rigidly to start at the robot's pose of the generator's first /odom; for a real base), one of origin, start_pose
    path:
      v_cruise: 0.0  # cruise speed along a path (0: the scenario's v_r); a file's v column caps it per waypoint [m/s], [0, 100]
      accel_max: 0.5  # tangential acceleration and deceleration of a path reference (also at most limit_fraction * limits.accel_v_max) [m/s^2], (0, 1e+06]
      lateral_accel_max: 1.0  # lateral acceleration v^2 |kappa| of a path reference [m/s^2], (0, 1e+06]
      angular_accel_max: 2.0  # angular acceleration of a path reference (also at most limit_fraction * limits.accel_omega_max) [rad/s^2], (0, 1e+06]
      turn_rate_max: 1.0  # angular speed of a turn in place (also within limits.*) [rad/s], (0, 1e+06]
      limit_fraction: 0.9  # share of limits.* (v, omega, wheel speed, accelerations) a path reference may use: headroom for the feedback, (0, 1]
      cusp: turn_in_place  # at a cusp (the route reverses): stop and turn in place, or refuse the path, one of turn_in_place, refuse
      cusp_angle: 2.0  # a waypoint where the route turns by more than this is a cusp [rad], (0, 3.14159]
      goal_tolerance: 0.05  # distance to the goal within which it is reached [m], (0, 1e+06]
      yaw_goal_tolerance: 0.1  # heading error within which the goal yaw (when the path gives one) is reached [rad], (0, 3.14159]
      goal_speed_tolerance: 0.02  # robot speed below which it is at rest at the goal [m/s], (0, 1e+06]
      goal_omega_tolerance: .inf  # turn rate below which the robot is at rest at the goal (Nav2 StoppedGoalChecker rot_stopped_velocity; inf: not checked) [rad/s], (0, inf]
      k_rho: 1.0  # arrival: distance gain of the point-stabilizing law [1/s], (0, 1e+06]
      k_alpha: 3.0  # arrival: bearing gain of the point-stabilizing law [1/s], (0, 1e+06]
      k_yaw: 2.0  # arrival: gain of the final turn to the goal yaw [1/s], (0, 1e+06]
      observer_tau: 0.0  # arrival: time constant of the velocity disturbance observer that holds the goal against biases and a turn deadband (0: none) [s], [0, 100]
      settle_time: 0.5  # a path run ends this long after the goal is reached [s], [0, 1e+06]
      goal_timeout: 30.0  # a path run gives up this long after the reference ends [s], (0, 1e+06]
