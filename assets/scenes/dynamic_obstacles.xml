<!--
  `dynamic_obstacles`: the empty arena plus eight obstacles, four boxes and four upright
  capsules, that move while the robot drives (irm_nav/envs/dynamic_obstacles.py draws their
  paths every episode and moves them every control step). They are mocap bodies in geom
  group 1 (movable): their poses live in mjx.Data.mocap_pos, where the lidar reads them.
  Both kinds reach above the lidar's 0.30 m plane.
-->
<mujoco model="dynamic_obstacles">
  <include file="../arena.xml"/>
  <include file="../p3dx.xml"/>
  <default>
    <default class="obstacle">
      <geom group="1" contype="0" conaffinity="0" material="box"/>
    </default>
  </default>
  <worldbody>
    <body name="obstacle0" mocap="true" pos="0 0 0.25"><geom name="obstacle0" class="obstacle" type="box" size="0.2 0.2 0.25"/></body>
    <body name="obstacle1" mocap="true" pos="0 0 0.25"><geom name="obstacle1" class="obstacle" type="box" size="0.2 0.2 0.25"/></body>
    <body name="obstacle2" mocap="true" pos="0 0 0.25"><geom name="obstacle2" class="obstacle" type="box" size="0.3 0.15 0.25"/></body>
    <body name="obstacle3" mocap="true" pos="0 0 0.25"><geom name="obstacle3" class="obstacle" type="box" size="0.3 0.15 0.25"/></body>
    <body name="obstacle4" mocap="true" pos="0 0 0.35"><geom name="obstacle4" class="obstacle" type="capsule" size="0.2 0.15"/></body>
    <body name="obstacle5" mocap="true" pos="0 0 0.35"><geom name="obstacle5" class="obstacle" type="capsule" size="0.2 0.15"/></body>
    <body name="obstacle6" mocap="true" pos="0 0 0.35"><geom name="obstacle6" class="obstacle" type="capsule" size="0.25 0.1"/></body>
    <body name="obstacle7" mocap="true" pos="0 0 0.35"><geom name="obstacle7" class="obstacle" type="capsule" size="0.25 0.1"/></body>
  </worldbody>
</mujoco>
