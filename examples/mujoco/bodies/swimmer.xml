<!-- Swimmer, written for odm from the Gymnasium v4 body facts (docs/design/0017): three capsules
     of length 1 and radius 0.1 in a viscous fluid (density 4000, viscosity 0.1), two joints of
     +-100 deg, gear 150; armature 0.1 on every joint, the root slides and hinge included (as
     Gymnasium's file has it); RK4 at 0.01 s; no contacts. -->
<mujoco model="swimmer">
  <compiler angle="degree" inertiafromgeom="true"/>
  <option collision="predefined" density="4000" integrator="RK4" timestep="0.01" viscosity="0.1"/>
  <default>
    <joint armature="0.1" limited="true"/>
    <geom conaffinity="0" condim="1" contype="0" density="1000" rgba="0.8 0.6 0.4 1"/>
    <motor ctrllimited="true" ctrlrange="-1 1"/>
  </default>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="40 40 0.1" pos="0 0 -0.1" rgba="0.8 0.9 0.8 1"/>
    <body name="torso" pos="0 0 0">
      <joint name="slider1" type="slide" axis="1 0 0" limited="false"/>
      <joint name="slider2" type="slide" axis="0 1 0" limited="false"/>
      <joint name="free_body_rot" type="hinge" axis="0 0 1" limited="false"/>
      <geom name="frontbody" type="capsule" fromto="1.5 0 0 0.5 0 0" size="0.1"/>
      <body name="mid" pos="0.5 0 0">
        <joint name="motor1_rot" type="hinge" axis="0 0 1" range="-100 100"/>
        <geom name="midbody" type="capsule" fromto="0 0 0 -1 0 0" size="0.1"/>
        <body name="back" pos="-1 0 0">
          <joint name="motor2_rot" type="hinge" axis="0 0 1" range="-100 100"/>
          <geom name="backbody" type="capsule" fromto="0 0 0 -1 0 0" size="0.1"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="motor1_rot" joint="motor1_rot" gear="150"/>
    <motor name="motor2_rot" joint="motor2_rot" gear="150"/>
  </actuator>
</mujoco>
