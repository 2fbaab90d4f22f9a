<!--
  The paper's robot (Sec. 5 of "Disturbances elimination with fuzzy sliding mode control for
  mobile robot trajectory tracking", AECE 2018): a two-wheel differential drive with two
  casters, m = 4 kg, I = 3 kg m^2 about the vertical axis, wheel radius R_a = 0.03 m, half
  track L = 0.15 m. The paper gives only m, I, R_a and L; the rest is stated here:
  - chassis 0.40 x 0.26 x 0.04 m, 3.8 kg, its inertia chosen so that the whole robot's yaw
    inertia is the paper's 3 kg m^2 (its roll and pitch inertias only keep the tensor
    physical: they do not act on flat ground);
  - two wheels, 0.1 kg each, on hinge joints about the body y axis; each touches the floor
    at one point (a sphere of the wheel's radius turning on its hinge: a knife-edge wheel,
    as the paper's model, eq. 1-2; a wide cylinder's two rim contacts would scrub when the
    robot turns in place and resist its yaw, which the paper's model has not); fsmc_ros
    adds the actuators (plant.actuation: motors for the dynamic controller's tau_R,
    tau_L, eq. 50-53, or wheel velocity servos);
  - two ball casters (radius 0.015 m) 0.17 m ahead of and behind the axle, frictionless
    (condim 1 and a higher priority, so the floor's friction does not apply to them);
  - a payload body (mass 0 by default; physics.payload_mass, physics.payload_offset);
  - the floor's friction is the wheels' (MuJoCo takes the larger of two geoms' friction):
    physics.friction sets both.
  Frames: REP 103 (x forward, y left, z up); base_link is the chassis body, its origin at
  the axle midpoint. The wheels' rotational inertia adds 2 I_w / R_a^2 = 0.1 kg (2.5 %) to
  the mass the torques accelerate: the paper's model has massless wheels.
-->
<mujoco model="paper_robot">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" cone="elliptic" impratio="10" integrator="implicitfast"/>
  <default>
    <geom solref="0.004 1" solimp="0.95 0.99 0.001"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.1" friction="1 0.005 0.0001"/>
    <body name="base_link" pos="0 0 0.03">
      <freejoint name="root"/>
      <inertial pos="0 0 0.02" mass="3.8" diaginertia="1.6 1.6 2.9955"/>
      <geom name="chassis" type="box" size="0.2 0.13 0.02" pos="0 0 0.02" contype="0"
            conaffinity="0" mass="0"/>
      <body name="right_wheel" pos="0 -0.15 0">
        <joint name="right_wheel_joint" type="hinge" axis="0 1 0" damping="0"/>
        <geom name="right_wheel" type="sphere" size="0.03" mass="0.1"
              friction="1 0.005 0.0001"/>
      </body>
      <body name="left_wheel" pos="0 0.15 0">
        <joint name="left_wheel_joint" type="hinge" axis="0 1 0" damping="0"/>
        <geom name="left_wheel" type="sphere" size="0.03" mass="0.1"
              friction="1 0.005 0.0001"/>
      </body>
      <geom name="front_caster" type="sphere" size="0.015" pos="0.17 0 -0.0145" condim="1"
            priority="1" friction="0 0 0" mass="0"/>
      <geom name="rear_caster" type="sphere" size="0.015" pos="-0.17 0 -0.0145" condim="1"
            priority="1" friction="0 0 0" mass="0"/>
      <body name="payload" pos="0 0 0.04">
        <inertial pos="0 0 0" mass="1e-9" diaginertia="1e-12 1e-12 1e-12"/>
      </body>
    </body>
  </worldbody>
</mujoco>
