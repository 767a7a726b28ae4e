<!--
  `procedural_maze`: the arena only. Its maze walls are a pool of mocap boxes that
  irm_nav/envs/procedural_maze.py adds in code and poses per episode from a layout drawn from
  a seed (irm_nav/maze.py); the compiled model shows layout 0 of the chosen pool.
-->
<mujoco model="procedural_maze">
  <include file="../arena.xml"/>
  <include file="../p3dx.xml"/>
</mujoco>
