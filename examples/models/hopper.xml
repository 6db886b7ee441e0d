<!-- A planar one-legged hopper in the form of the widely used MuJoCo hopper benchmark: torso,
     thigh, leg and foot capsules (density 1000 kg/m^3, 15.8 kg in all), a planar base (slide x,
     slide z, hinge about y), three motors of +-200 N.m. The foot touches the floor through two
     small spheres (1 mm) at its ends, whose lowest points are the heel and toe sites. A plan
     pivots about a site (a point contact); a sphere of radius r rolls instead, its contact
     point moving by r per radian and its bottom sinking r (1 - cos theta) below a pinned site:
     with 1 cm spheres the toe-off's 22 deg turn put the toe 0.74 mm into the floor at take-off
     and the replayed launch came out 0.042 m/s too fast upwards (0.013 m/s with 1 mm); a foot
     rolling on the 6 cm end of its capsule would move its contact point by 6 cm per radian.
     Contact parameters are MuJoCo's defaults (stc-mj's contact replay chooses solref from the
     mesh step). -->
<mujoco model="hopper">
  <compiler angle="radian" inertiafromgeom="true"/>
  <option timestep="0.002" integrator="RK4"/>
  <default>
    <joint type="hinge" axis="0 -1 0" damping="1" armature="1" limited="true"/>
    <geom type="capsule" condim="3" friction="0.9 0.005 0.0001" density="1000" rgba="0.8 0.6 0.4 1"/>
    <motor ctrllimited="true" ctrlrange="-1 1" gear="200"/>
    <site size="0.01" rgba="1 0 0 1"/>
  </default>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="20 2 0.1" rgba="0.85 0.9 0.85 1"/>
    <body name="torso" pos="0 0 1.25">
      <joint name="rootx" type="slide" axis="1 0 0" limited="false" damping="0" armature="0"/>
      <joint name="rootz" type="slide" axis="0 0 1" limited="false" damping="0" armature="0"/>
      <joint name="rooty" type="hinge" axis="0 1 0" limited="false" damping="0" armature="0"/>
      <geom name="torso" fromto="0 0 0.2 0 0 -0.2" size="0.05"/>
      <site name="head" pos="0 0 0.25"/>
      <body name="thigh" pos="0 0 -0.2">
        <joint name="thigh_joint" range="-2.618 0"/>
        <geom name="thigh" fromto="0 0 0 0 0 -0.45" size="0.05"/>
        <body name="leg" pos="0 0 -0.45">
          <joint name="leg_joint" range="-2.618 0"/>
          <geom name="leg" fromto="0 0 0 0 0 -0.5" size="0.04"/>
          <body name="foot" pos="0 0 -0.5">
            <joint name="foot_joint" range="-0.785 0.785"/>
            <geom name="foot" fromto="-0.13 0 0 0.26 0 0" size="0.06" contype="0" conaffinity="0"/>
            <geom name="heel" type="sphere" pos="-0.13 0 -0.059" size="0.001"/>
            <geom name="toe" type="sphere" pos="0.26 0 -0.059" size="0.001"/>
            <site name="heel" pos="-0.13 0 -0.06"/>
            <site name="toe" pos="0.26 0 -0.06"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="thigh" joint="thigh_joint"/>
    <motor name="leg" joint="leg_joint"/>
    <motor name="foot" joint="foot_joint"/>
  </actuator>
</mujoco>
