# The paper's robot (config/robots/paper_robot.xml: m = 4 kg, I = 3 kg m^2, R_a = 0.03 m,
# L = 0.15 m, two casters) on MuJoCo physics, driven by the paper's whole chain: the
# kinematic laws -> the exponential sliding mode torque law (eq. 50-53) -> tau_R, tau_L on
# the wheel motors -> tyres on ground of friction 1. The scenario is the paper's (Sec. 5,
# gains of config/paper.yaml, 1 kHz) on the consistent circle; the dynamic disturbance
# R(t) of eq. 59 pushes the chassis (the kinematic dv, d_omega of eq. 58 have no place on a
# torque-driven physics plant: doc/physics.md). The pose is measured (base.odometry: truth,
# as the paper's state feedback).
#   fsmc sim --config config/mujoco_paper_robot.yaml
/**:
  ros__parameters:
    plant:
      model: mujoco
      mjcf: robots/paper_robot.xml
      left_wheel_joints: [left_wheel_joint]
      right_wheel_joints: [right_wheel_joint]
      actuation: torque
    physics:
      timestep: 0.001  # one physics step per control step [s]
      friction: 1.0  # rubber on a dry floor
      # motors sized to the wheels' grip: a wheel carries m g / 2 = 19.6 N, so it slips
      # above mu m g R / 2 = 0.59 N*m (the paper's model has no such limit; its first step
      # asks 707 N*m: doc/physics.md)
      motor_torque_max: 0.5  # [N*m]
    dynamic:
      tau_max: 0.5  # the controller knows its motors' limit [N*m]
    base:
      odometry: truth
    scenario:
      trajectory: circle
      reference: consistent
      duration: 10.0  # [s]
      dt: 0.001  # [s]
