<!--
  A four-wheel skid steer of the 50 kg outdoor class, sized after the public specification
  of the Clearpath Husky A200 (50 kg, 0.33 m wheels, 0.555 m track, 0.512 m wheelbase,
  990 x 670 x 390 mm, 1.0 m/s): not that robot's model, a body of its size and mass.
  - chassis: 39.5 kg, a 0.80 x 0.45 x 0.20 m box whose centre is 0.10 m above the axles
    (inertia of a uniform box);
  - four wheels: radius 0.165 m, width 0.114 m, 2.6 kg each (solid cylinders), on hinge
    joints about the body y axis; each side's two wheels get the same set point
    (plant.left_wheel_joints, plant.right_wheel_joints), as a skid steer's single motor per
    side, belt-coupled, does;
  - each wheel's gearmotor reflects its rotor inertia through the gearbox onto the joint
    (armature 0.3 kg m^2: an estimate, J_rotor N^2 ~ 5e-5 kg m^2 x 78.7^2 for a 78.7:1
    gearmotor); with the wheel's own inertia it sets how the contact shares longitudinal
    and lateral slip when the robot skids (doc/physics.md);
  - the actuators are added by fsmc_ros (plant.actuation: wheel velocity servos, or
    motors), with the gains and torque limit of physics.servo_kp, servo_kv,
    servo_torque_max;
  - the tyres' friction is physics.friction (default 0.7, rubber on dry ground), set on the
    wheels and the floor alike (MuJoCo takes the larger of two geoms' friction); torsional
    friction of the contact patch 0.02 m;
  - a payload body (mass 0 by default; physics.payload_mass, physics.payload_offset).
  Frames: REP 103 (x forward, y left, z up); base_link is at the axles' centre.
-->
<mujoco model="skid_steer">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" cone="elliptic" impratio="10" integrator="implicitfast"/>
  <default>
    <geom solref="0.004 1" solimp="0.95 0.99 0.001"/>
    <default class="wheel">
      <geom type="cylinder" size="0.165 0.057" euler="1.5707963267948966 0 0" mass="2.6"
            condim="4" friction="0.7 0.02 0.0001" margin="0.002"/>
      <joint type="hinge" axis="0 1 0" damping="0.05" armature="0.3"/>
    </default>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.1" friction="0.7 0.02 0.0001" condim="4"/>
    <body name="base_link" pos="0 0 0.165">
      <freejoint name="root"/>
      <geom name="chassis" type="box" size="0.4 0.225 0.1" pos="0 0 0.1" mass="39.6"
            contype="0" conaffinity="0"/>
      <body name="front_left_wheel" pos="0.256 0.2775 0">
        <joint name="front_left_wheel_joint" class="wheel"/>
        <geom name="front_left_wheel" class="wheel"/>
      </body>
      <body name="rear_left_wheel" pos="-0.256 0.2775 0">
        <joint name="rear_left_wheel_joint" class="wheel"/>
        <geom name="rear_left_wheel" class="wheel"/>
      </body>
      <body name="front_right_wheel" pos="0.256 -0.2775 0">
        <joint name="front_right_wheel_joint" class="wheel"/>
        <geom name="front_right_wheel" class="wheel"/>
      </body>
      <body name="rear_right_wheel" pos="-0.256 -0.2775 0">
        <joint name="rear_right_wheel_joint" class="wheel"/>
        <geom name="rear_right_wheel" class="wheel"/>
      </body>
      <body name="payload" pos="0 0 0.2">
        <inertial pos="0 0 0" mass="1e-9" diaginertia="1e-12 1e-12 1e-12"/>
      </body>
    </body>
  </worldbody>
</mujoco>
