<!--
  atg's composition of the vendored Fetch (mjcf/, unedited; mjcf/PROVENANCE.md): the files are
  fragments that gymnasium-robotics includes from its task files, so this file includes them the
  same way. Everything atg changes is made at load (sim_worker/sim/fetch_world.py).
-->
<mujoco model="fetch">
  <compiler angle="radian" meshdir="mjcf" texturedir="mjcf"/>
  <include file="mjcf/shared.xml"/>
  <worldbody>
    <include file="mjcf/robot.xml"/>
  </worldbody>
</mujoco>
