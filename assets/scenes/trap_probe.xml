<!--
  `trap_probe`: a hard-exploration probe. A U-shaped trap opening west, 4 m deep and 4 m
  wide, sits in the middle of the 10 x 10 m arena. Episodes start inside it (a dead end)
  and their goals lie just behind its closed east side, so the straight line runs into the
  trap's base: every pair's shortest path leaves the trap westward and goes around one of
  its arms, at least 8 m and at least twice the straight line (tests/test_regions.py
  checks this on the free-space grid). The start and goal regions are in
  irm_nav/envs/trap_probe.py. Walls are 0.1 m thick and 0.5 m high.
-->
<mujoco model="trap_probe">
  <include file="../arena.xml"/>
  <include file="../p3dx.xml"/>
  <worldbody>
    <geom name="trap_base" class="wall" pos="1.5 0 0.25" size="0.05 2.05 0.25"/>
    <geom name="trap_north" class="wall" pos="-0.5 2 0.25" size="2.05 0.05 0.25"/>
    <geom name="trap_south" class="wall" pos="-0.5 -2 0.25" size="2.05 0.05 0.25"/>
  </worldbody>
</mujoco>
