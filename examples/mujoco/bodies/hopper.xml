<!-- Hopper, written for odm from the Gymnasium v4 body facts (docs/design/0017):
     capsules torso r 0.05 half-length 0.2 centred at z 1.25, thigh r 0.05 hl 0.225,
     leg r 0.04 hl 0.25, foot r 0.06 hl 0.195; thigh/leg range [-150, 0] deg, foot +-45 deg;
     gear 200, armature 1,
     damping 1; RK4 at 0.002 s. Frictions as Gymnasium v4's hopper.xml: the floor has MuJoCo's
     default 1 0.005 0.0001, torso, thigh and leg 0.9, the foot 2 (torsional and rolling
     coefficients MuJoCo's defaults 0.005 and 0.0001). Local coordinates. -->
<mujoco model="hopper">
  <compiler angle="degree" inertiafromgeom="true"/>
  <option integrator="RK4" timestep="0.002"/>
  <default>
    <joint armature="1" damping="1" limited="true"/>
    <geom conaffinity="1" condim="1" contype="1" margin="0.001" friction="1 0.005 0.0001"
          solimp="0.8 0.8 0.01" solref="0.02 1" rgba="0.8 0.6 0.4 1"/>
    <motor ctrllimited="true" ctrlrange="-1 1"/>
  </default>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="20 20 0.125" condim="3" rgba="0.8 0.9 0.8 1"/>
    <body name="torso" pos="0 0 1.25">
      <!-- the root: x and z slides, pitch hinge; rootz reads the height (ref = start height) -->
      <joint name="rootx" type="slide" axis="1 0 0" limited="false" armature="0" damping="0" stiffness="0"/>
      <joint name="rootz" type="slide" axis="0 0 1" ref="1.25" limited="false" armature="0" damping="0" stiffness="0"/>
      <joint name="rooty" type="hinge" axis="0 1 0" limited="false" armature="0" damping="0" stiffness="0"/>
      <geom name="torso_geom" type="capsule" fromto="0 0 0.2 0 0 -0.2" size="0.05" friction="0.9 0.005 0.0001"/>
      <body name="thigh" pos="0 0 -0.2">
        <joint name="thigh_joint" type="hinge" axis="0 -1 0" range="-150 0"/>
        <geom name="thigh_geom" type="capsule" fromto="0 0 0 0 0 -0.45" size="0.05" friction="0.9 0.005 0.0001"/>
        <body name="leg" pos="0 0 -0.45">
          <joint name="leg_joint" type="hinge" axis="0 -1 0" range="-150 0"/>
          <geom name="leg_geom" type="capsule" fromto="0 0 0 0 0 -0.5" size="0.04" friction="0.9 0.005 0.0001"/>
          <body name="foot" pos="0 0 -0.5">
            <joint name="foot_joint" type="hinge" axis="0 -1 0" range="-45 45"/>
            <geom name="foot_geom" type="capsule" fromto="-0.13 0 0 0.26 0 0" size="0.06" friction="2 0.005 0.0001"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="thigh_joint" joint="thigh_joint" gear="200"/>
    <motor name="leg_joint" joint="leg_joint" gear="200"/>
    <motor name="foot_joint" joint="foot_joint" gear="200"/>
  </actuator>
</mujoco>
