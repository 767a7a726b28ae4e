<!--
  The 10 x 10 m walled arena shared by every scene: floor, outer walls, light, the goal
  marker and the physics options. Scenes include this file and p3dx.xml, then add their
  own interior obstacles. Every obstacle the lidar must see is a box (mjx.ray never hits
  cylinders) with a material (mjx.ray fails on a model without one), in geom group 0
  (static) or 1 (movable).
-->
<mujoco>
  <!-- timestep is overwritten by the environment (control_dt / substeps) -->
  <option timestep="0.02" integrator="implicitfast" iterations="4" ls_iterations="8"/>
  <compiler angle="degree"/>
  <visual><global offwidth="800" offheight="800"/></visual>

  <custom>
    <!-- free-space bounds for start / goal / box sampling: xmin ymin xmax ymax (m) -->
    <numeric name="arena_bounds" data="-5 -5 5 5"/>
  </custom>

  <default>
    <default class="wall">
      <geom type="box" group="0" contype="0" conaffinity="0" material="wall"/>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" width="512" height="512" rgb1="0.85 0.85 0.85" rgb2="0.75 0.75 0.75"/>
    <material name="floor" texture="grid" texrepeat="10 10"/>
    <material name="wall" rgba="0.35 0.4 0.5 1"/>
    <material name="box" rgba="0.8 0.55 0.2 1"/>
  </asset>

  <worldbody>
    <light pos="0 0 8" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="6 6 0.1" group="2" contype="0" conaffinity="2" material="floor"/>
    <!-- outer walls: 0.1 m thick, 0.5 m high, inner faces at +-4.95 m -->
    <geom name="wall_north" class="wall" pos="0 5 0.25" size="5.05 0.05 0.25"/>
    <geom name="wall_south" class="wall" pos="0 -5 0.25" size="5.05 0.05 0.25"/>
    <geom name="wall_east" class="wall" pos="5 0 0.25" size="0.05 4.95 0.25"/>
    <geom name="wall_west" class="wall" pos="-5 0 0.25" size="0.05 4.95 0.25"/>
    <!-- the goal: a mocap body with a site only, so that it is neither hit by the lidar nor touched -->
    <body name="goal" mocap="true" pos="0 0 0">
      <site name="goal" type="cylinder" size="0.3 0.005" rgba="0.1 0.8 0.2 0.5"/>
    </body>
  </worldbody>
</mujoco>
