<!--
  Pioneer 3-DX (Adept MobileRobots), written for this project from its published dimensions.
  No public MJCF model of this robot exists; the numbers below come from the public specs
  collected in ../shared/reference/navigation-facts.md (sources disagree slightly; the chosen
  value is noted beside each):
    body length 0.455-0.485 m      -> chassis 0.455 m long
    overall width 0.381 m          -> wheel outer faces at +-0.19 m
    height 0.217-0.237 m           -> top plate at 0.237 m
    drive wheel diameter 0.195 m   -> radius 0.0975 m
    wheel separation 0.31-0.33 m   -> 0.33 m between wheel centres
    rear caster about 0.0375 m     -> caster sphere radius 0.0375 m
    mass about 9 kg                -> 2.9 (chassis) + 5.0 (three lead-acid batteries low in the
                                      body) + 2 x 0.4 (wheels) + 0.1 (caster) + 0.2 (laser)
  The body frame sits on the floor under the midpoint of the wheel axle (the centre of
  rotation of a differential drive); x points forward, z up.

  As written here the robot is the `wheeled` (fidelity) model: a free base, two wheel hinges
  driven by velocity actuators, wheels touching the floor through contacts, a frictionless
  (condim 1, priority 1 so that its contact with the floor stays frictionless) caster. irm_nav.robot turns it into the `planar` model (slide-x / slide-y /
  hinge-yaw base, no contacts) when that mode is chosen.

  Geom groups (shared with the scenes): 0 static obstacles, 1 movable obstacles, 2 floor,
  3 robot, 4 markers. The lidar sees groups 0 and 1 only.
  Contact bits: robot geoms contype 2 / conaffinity 0, the floor contype 0 / conaffinity 2, so
  only wheel-floor and caster-floor pairs exist. Walls touch nothing: collisions with
  obstacles are detected geometrically from the footprint (irm_nav.geometry).
-->
<mujoco model="p3dx">
  <default>
    <default class="p3dx">
      <geom group="3" contype="0" conaffinity="0" material="p3dx_red"/>
      <default class="p3dx_contact">
        <geom contype="2" conaffinity="0" rgba="0 0 0 0"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="p3dx_red" rgba="0.75 0.12 0.1 1"/>
    <material name="p3dx_black" rgba="0.1 0.1 0.1 1"/>
  </asset>

  <worldbody>
    <body name="base" pos="0 0 0" childclass="p3dx">
      <freejoint name="base_free"/>
      <!-- footprint of the robot as the collision check sees it: 0.455 x 0.381 m, centre 4 cm
           behind the axle (the chassis overhangs more to the rear, where the caster is) -->
      <site name="footprint" type="box" pos="-0.04 0 0.01" size="0.2275 0.1905 0.01" rgba="1 1 0 0.2"/>
      <geom name="chassis" type="box" pos="-0.04 0 0.145" size="0.2275 0.13 0.0825" mass="2.9"/>
      <geom name="batteries" type="box" pos="-0.09 0 0.085" size="0.09 0.1 0.02" mass="5.0" material="p3dx_black"/>
      <geom name="top_plate" type="box" pos="-0.04 0 0.232" size="0.2275 0.16 0.005" mass="0"/>
      <!-- SICK LMS200-like 2D laser on the front of the top plate, 180 degrees forward -->
      <geom name="laser" type="box" pos="0.12 0 0.27" size="0.05 0.05 0.035" material="p3dx_black" mass="0.2"/>
      <site name="lidar" pos="0.12 0 0.30" size="0.02"/>
      <body name="wheel_left" pos="0 0.165 0.0975">
        <joint name="wheel_left" type="hinge" axis="0 1 0" damping="0.001" armature="0.02"/>
        <geom name="wheel_left_visual" type="cylinder" size="0.0975 0.025" euler="90 0 0" material="p3dx_black" mass="0.4"/>
        <geom name="wheel_left_contact" class="p3dx_contact" type="sphere" size="0.0975" mass="0" friction="1.5 0.005 0.0001"/>
      </body>
      <body name="wheel_right" pos="0 -0.165 0.0975">
        <joint name="wheel_right" type="hinge" axis="0 1 0" damping="0.001" armature="0.02"/>
        <geom name="wheel_right_visual" type="cylinder" size="0.0975 0.025" euler="90 0 0" material="p3dx_black" mass="0.4"/>
        <geom name="wheel_right_contact" class="p3dx_contact" type="sphere" size="0.0975" mass="0" friction="1.5 0.005 0.0001"/>
      </body>
      <geom name="caster" class="p3dx_contact" type="sphere" pos="-0.2 0 0.0375" size="0.0375" condim="1" priority="1" mass="0.1" rgba="0.1 0.1 0.1 1"/>
    </body>
  </worldbody>

  <actuator>
    <!-- wheel speed servos (rad/s). The wheels' armature stands for the geared motor's
         reflected rotor inertia; without it the stiff servo on a 2 g m^2 wheel chatters
         against the soft contact. The torque bound (4 N m -> 41 N at the floor) stays under
         floor friction (1.5 x about 40 N per wheel) and is not reached while the set-point
         ramps at the environment's acceleration limits (accel_max, alpha_max), which keeps
         braking gentle enough not to tip the robot (centre of mass 6 cm behind the axle).
         Staying clear of the bound also matters for MJX, whose implicit integrator keeps
         the servo's damping even while the force is clamped, unlike MuJoCo's. -->
    <velocity name="wheel_left" joint="wheel_left" kv="3" forcerange="-4 4"/>
    <velocity name="wheel_right" joint="wheel_right" kv="3" forcerange="-4 4"/>
  </actuator>
</mujoco>
