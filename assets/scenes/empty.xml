<!-- `empty`: the arena's outer walls only, for sanity checks. -->
<mujoco model="empty">
  <include file="../arena.xml"/>
  <include file="../p3dx.xml"/>
</mujoco>
