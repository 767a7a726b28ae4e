<!--
  TurtleBot3 Burger (ROBOTIS), written for this project from its published dimensions: the
  e-Manual's specification table and the URDF of ROBOTIS-GIT/turtlebot3
  (turtlebot3_description/urdf/turtlebot3_burger.urdf, with the wheel and lidar figures of
  turtlebot3_burger.gazebo.xacro):
    footprint 138 x 178 mm          -> footprint site 0.138 x 0.178 m, centre 0.032 m behind
                                       the axle (the URDF's base_link collision box and scan
                                       frame sit at x = -0.032)
    height 192 mm                   -> the LDS-01's top at 0.192 m
    wheel radius 0.033 m            -> wheel centres 0.033 m above the floor
    wheel separation 0.160 m        -> wheels at y = +-0.08
    wheel width 0.018 m             -> outer faces at +-0.089 m (the 178 mm width)
    ball caster 0.081 m behind the axle
    mass about 1 kg                 -> 0.525 (plates, boards) + 0.30 (motors and battery on the
                                       bottom plate) + 2 x 0.0285 (wheels, as in the URDF)
                                       + 0.005 (caster) + 0.114 (LDS-01, as in the URDF) = 1.001
    LDS-01 lidar on top, 360 degrees, scan centre at (-0.032, 0, 0.182): the URDF's base_scan
  The body frame sits on the floor under the midpoint of the wheel axle (the centre of
  rotation of a differential drive); x points forward, z up.

  Names are those of p3dx.xml (body base, joint base_free, wheel hinges and servos
  wheel_left / wheel_right, contact geoms wheel_left_contact / wheel_right_contact, sites
  footprint and lidar), so that the environment and irm_nav.envs.robot drive either robot;
  the robot's dimensions for the code are its entry in irm_nav/envs/robot.py (ROBOTS).

  As written here the robot is the `wheeled` (fidelity) model: a free base, two wheel hinges
  driven by velocity actuators, wheels touching the floor through contacts, a frictionless
  (condim 1, priority 1) caster. Geom groups and contact bits are those of p3dx.xml: the
  robot is group 3 (never seen by the lidar), contype 2 / conaffinity 0, so only wheel-floor
  and caster-floor contacts exist.
-->
<mujoco model="turtlebot3_burger">
  <default>
    <default class="turtlebot3">
      <geom group="3" contype="0" conaffinity="0" material="turtlebot3_grey"/>
      <default class="turtlebot3_contact">
        <geom contype="2" conaffinity="0" rgba="0 0 0 0"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="turtlebot3_grey" rgba="0.4 0.4 0.4 1"/>
    <material name="turtlebot3_black" rgba="0.1 0.1 0.1 1"/>
  </asset>

  <worldbody>
    <body name="base" pos="0 0 0" childclass="turtlebot3">
      <freejoint name="base_free"/>
      <!-- footprint of the robot as the collision check sees it: 0.138 x 0.178 m -->
      <site name="footprint" type="box" pos="-0.032 0 0.01" size="0.069 0.089 0.01" rgba="1 1 0 0.2"/>
      <!-- the stack of plates, boards and standoffs, 0.14 m square as the URDF's collision box -->
      <geom name="chassis" type="box" pos="-0.032 0 0.0915" size="0.069 0.07 0.0715" mass="0.525"/>
      <!-- the two Dynamixel motors and the battery on the bottom plate -->
      <geom name="drive" type="box" pos="-0.032 0 0.035" size="0.04 0.06 0.015" mass="0.30" material="turtlebot3_black"/>
      <!-- LDS-01 (about 70 x 96 x 40 mm); the scan plane at 0.182 m -->
      <geom name="laser" type="box" pos="-0.032 0 0.1825" size="0.048 0.035 0.0095" material="turtlebot3_black" mass="0.114"/>
      <site name="lidar" pos="-0.032 0 0.182" size="0.01"/>
      <body name="wheel_left" pos="0 0.08 0.033">
        <joint name="wheel_left" type="hinge" axis="0 1 0" damping="0.00005" armature="0.0005"/>
        <geom name="wheel_left_visual" type="cylinder" size="0.033 0.009" euler="90 0 0" material="turtlebot3_black" mass="0.0285"/>
        <geom name="wheel_left_contact" class="turtlebot3_contact" type="sphere" size="0.033" mass="0" friction="1.5 0.005 0.0001"/>
      </body>
      <body name="wheel_right" pos="0 -0.08 0.033">
        <joint name="wheel_right" type="hinge" axis="0 1 0" damping="0.00005" armature="0.0005"/>
        <geom name="wheel_right_visual" type="cylinder" size="0.033 0.009" euler="90 0 0" material="turtlebot3_black" mass="0.0285"/>
        <geom name="wheel_right_contact" class="turtlebot3_contact" type="sphere" size="0.033" mass="0" friction="1.5 0.005 0.0001"/>
      </body>
      <geom name="caster" class="turtlebot3_contact" type="sphere" pos="-0.081 0 0.006" size="0.006" condim="1" priority="1" mass="0.005" rgba="0.1 0.1 0.1 1"/>
    </body>
  </worldbody>

  <actuator>
    <!-- wheel speed servos (rad/s). The armature stands for the geared Dynamixel's reflected
         rotor inertia, as in p3dx.xml. kv gives the wheel about a 20 ms time constant with the
         robot's mass it carries. The torque bound (0.15 N m -> 4.5 N at the floor) stays under
         floor friction (1.5 x about 4.9 N per wheel) and is not reached while the set-point
         ramps at the environment's acceleration limits (accel_max, alpha_max): the ramp needs
         about 0.08 N m per wheel, which keeps braking clear of tipping the robot forward
         (centre of mass 3 cm behind the axle, 7 cm high: it tips beyond about 4 m/s^2). -->
    <velocity name="wheel_left" joint="wheel_left" kv="0.05" forcerange="-0.15 0.15"/>
    <velocity name="wheel_right" joint="wheel_right" kv="0.05" forcerange="-0.15 0.15"/>
  </actuator>
</mujoco>
