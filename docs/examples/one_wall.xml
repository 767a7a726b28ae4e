<!--
  A custom scene, loadable from anywhere: `envs.make("empty", scene="path/to/one_wall.xml")`
  or `make train ARGS="env.scene=path/to/one_wall.xml" ENV=empty`. arena.xml (floor, outer
  walls, the arena's extent) and p3dx.xml (the robot) come from the package's assets.
  Static walls are boxes of the arena's `wall` class (group 0: seen by the lidar and the
  collision check), 0.5 m high, centred at z = 0.25.
-->
<mujoco model="one_wall">
  <include file="arena.xml"/>
  <include file="p3dx.xml"/>
  <worldbody>
    <geom name="wall" class="wall" pos="2 0 0.25" size="0.05 1.5 0.25"/>
  </worldbody>
</mujoco>
