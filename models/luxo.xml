<!--
  The thesis lamp (Table 5.1): three solid aluminium cylinders in a chain, moving in the vertical
  x-z plane (thesis y = MuJoCo z). The root has a planar free base: slide x, slide z and a hinge for
  the absolute angle of link 1. Hinge axes point along -y so that a positive angle turns +x towards
  +z (counter-clockwise seen from -y), the thesis's convention.

  The only actuators are two variable-stiffness angular springs. Each is a `general` actuator with
  an affine gain: force = ctrl * (rest - angle), so ctrl is the stiffness in N.m/rad and MuJoCo
  itself computes the spring torque. Rest angles are 0 (links aligned), as in the thesis's tables.

  The floor is drawn but contacts are disabled: the motion is a contact-free flight, and the floor
  is a constraint of the optimisation (no point of the lamp's axis below z = 0). Control clamping
  is disabled so that a stiffness schedule is replayed as given; ctrlrange records the thesis's
  mechanical bounds (0..1000 N.m/rad).
-->
<mujoco model="luxo">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 -9.81" timestep="0.0009765625" integrator="RK4">
    <flag contact="disable" clampctrl="disable"/>
  </option>

  <default>
    <geom type="cylinder" density="2700" contype="0" conaffinity="0"/>
    <joint type="hinge" axis="0 -1 0" limited="false"/>
  </default>

  <visual>
    <global offwidth="1280" offheight="720"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".85 .85 .85" rgb2=".75 .75 .75"
             width="512" height="512"/>
    <material name="floor" texture="grid" texrepeat="8 8" texuniform="true"/>
  </asset>

  <worldbody>
    <light name="sun" pos="2 -3 4" dir="-0.3 0.6 -0.8" directional="true"/>
    <geom name="floor" type="plane" size="10 2 0.1" pos="2 0 0" material="floor"/>
    <camera name="side" pos="2 -6 1.5" xyaxes="1 0 0 0 0.24 0.97"/>

    <body name="link1">
      <joint name="base_x" type="slide" axis="1 0 0"/>
      <joint name="base_z" type="slide" axis="0 0 1"/>
      <joint name="q1"/>
      <geom name="link1" fromto="0 0 0 0.4 0 0" size="0.02" rgba="0.8 0.3 0.2 1"/>
      <site name="base" pos="0 0 0"/>
      <site name="tip1" pos="0.4 0 0"/>
      <body name="link2" pos="0.4 0 0">
        <joint name="joint2"/>
        <geom name="link2" fromto="0 0 0 0.4 0 0" size="0.005" rgba="0.3 0.3 0.8 1"/>
        <site name="tip2" pos="0.4 0 0"/>
        <body name="link3" pos="0.4 0 0">
          <joint name="joint3"/>
          <geom name="link3" fromto="0 0 0 0.15 0 0" size="0.01" rgba="0.9 0.8 0.2 1"/>
          <site name="tip3" pos="0.15 0 0"/>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="spring1" joint="joint2" gaintype="affine" gainprm="0 -1 0" biastype="none"
             ctrlrange="0 1000"/>
    <general name="spring2" joint="joint3" gaintype="affine" gainprm="0 -1 0" biastype="none"
             ctrlrange="0 1000"/>
  </actuator>
</mujoco>
