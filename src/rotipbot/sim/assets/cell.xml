<!-- What every simulated cell shares; rotipbot.sim.cell adds the stand, the stack and the
     gripper for its config with MjSpec. The timestep is the config's. -->
<mujoco model="rotipbot_cell">
  <compiler angle="radian" autolimits="true"/>
  <!-- autoreset off: an unstable step must end the task by name (SimCell.step), not restart the
       world at t = 0 under a strategy that goes on as if nothing happened -->
  <option integrator="implicitfast" cone="elliptic" impratio="100" solver="Newton" noslip_iterations="10">
    <flag autoreset="disable"/>
  </option>
  <visual><global offwidth="640" offheight="480"/><quality shadowsize="1024" offsamples="16"/><map znear="0.01"/></visual>
  <default><geom solref="0.002 1" solimp="0.999 0.99999 0.0001"/></default>
  <asset>
    <texture name="grid" type="2d" builtin="checker" width="256" height="256" rgb1="0.55 0.5 0.45" rgb2="0.5 0.45 0.4"/>
    <material name="table" texture="grid" texrepeat="8 8"/>
  </asset>
  <worldbody>
    <light pos="0.4 0 1.2" dir="0.2 0.1 -1" directional="true" diffuse="0.8 0.8 0.8" ambient="0.25 0.25 0.25"/>
    <geom name="table" type="plane" pos="0.4 0 -0.03" size="0.6 0.6 0.01" material="table" contype="0" conaffinity="0"/>
  </worldbody>
</mujoco>
