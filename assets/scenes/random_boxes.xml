<!--
  `random_boxes` (the lineage's training world): the arena with a few interior walls plus
  four boxes that the environment re-places every episode, at least 1.5 m from the start and
  the goal. The boxes are mocap bodies: their poses live in mjx.Data.mocap_pos / mocap_quat.
-->
<mujoco model="random_boxes">
  <include file="../arena.xml"/>
  <include file="../p3dx.xml"/>
  <default>
    <default class="box">
      <geom type="box" group="1" contype="0" conaffinity="0" material="box" size="0.25 0.25 0.25"/>
    </default>
  </default>
  <worldbody>
    <geom name="inner_west" class="wall" pos="-2.5 1 0.25" size="0.05 1.5 0.25"/>
    <geom name="inner_south" class="wall" pos="1.5 -2 0.25" size="1.5 0.05 0.25"/>
    <geom name="inner_east" class="wall" pos="2.5 2.5 0.25" size="0.05 1 0.25"/>
    <body name="box0" mocap="true" pos="0 0 0.25"><geom name="box0" class="box"/></body>
    <body name="box1" mocap="true" pos="0 0 0.25"><geom name="box1" class="box"/></body>
    <body name="box2" mocap="true" pos="0 0 0.25"><geom name="box2" class="box"/></body>
    <body name="box3" mocap="true" pos="0 0 0.25"><geom name="box3" class="box"/></body>
  </worldbody>
</mujoco>
