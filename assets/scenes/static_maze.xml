<!--
  `static_maze` (the default scene): the 10 x 10 m arena with fixed interior walls that make
  rooms with narrow doors, corridors, a U-shaped trap and dead ends, so that driving straight
  at the goal gets the robot stuck (local optima). Nothing here ever moves.
  Walls are 0.1 m thick and 0.5 m high; positions are wall centres, sizes half-extents.
-->
<mujoco model="static_maze">
  <include file="../arena.xml"/>
  <include file="../p3dx.xml"/>
  <worldbody>
    <!-- north-west room, entered through a 1.5 m door in its east wall -->
    <geom name="room_nw_south" class="wall" pos="-3 1.5 0.25" size="2 0.05 0.25"/>
    <geom name="room_nw_east" class="wall" pos="-1 2.5 0.25" size="0.05 1.05 0.25"/>
    <!-- north-east: a long wall with a corridor above it and a pocket below it, open south -->
    <geom name="corridor_ne" class="wall" pos="3 2.5 0.25" size="2 0.05 0.25"/>
    <geom name="pocket_e" class="wall" pos="3.5 1.25 0.25" size="0.05 1.2 0.25"/>
    <!-- centre: a U-shaped trap opening north -->
    <geom name="trap_bottom" class="wall" pos="0.75 -0.5 0.25" size="1.3 0.05 0.25"/>
    <geom name="trap_west" class="wall" pos="-0.5 0.25 0.25" size="0.05 0.7 0.25"/>
    <geom name="trap_east" class="wall" pos="2 0.25 0.25" size="0.05 0.7 0.25"/>
    <!-- south-west: a dead-end corridor between two walls -->
    <geom name="deadend_east" class="wall" pos="-2.5 -3.25 0.25" size="0.05 1.7 0.25"/>
    <geom name="deadend_north" class="wall" pos="-3.3 -1.5 0.25" size="0.85 0.05 0.25"/>
    <!-- south: a wall splitting the south half, passable north of it -->
    <geom name="spine_s" class="wall" pos="0.5 -3.6 0.25" size="0.05 1.35 0.25"/>
    <!-- south-east room with a 1.2 m door on its north side -->
    <geom name="room_se_west" class="wall" pos="2.5 -3.5 0.25" size="0.05 1.45 0.25"/>
    <geom name="room_se_north" class="wall" pos="3.15 -2 0.25" size="0.7 0.05 0.25"/>
  </worldbody>
</mujoco>
