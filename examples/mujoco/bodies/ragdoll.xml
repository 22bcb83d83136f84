<!-- Ragdoll, written for odm as a MuJoCo stand-in for Unity ML-Agents' Walker (the paper's
     "walker"; docs/design/0072): its 16 body parts (hips, spine, chest, head, thighs, shins,
     feet, upper arms, forearms, hands) in its tree, joined by 26 hinges with its degrees of
     freedom per part (chest 3, spine 3, head 2, thigh 2, shin 1, foot 3, upper arm 2, forearm 1,
     hands welded). Each hinge has a motor of ctrlrange +-1 whose gear is the joint's largest
     torque; the task (ragdoll_task.hpp) turns the 39 actions (26 target angles, 13 strengths)
     into a PD torque at every physics step. Masses: hips 15, spine 10, chest 8 as ML-Agents'
     docs; the others chosen (total 75 kg). Faces +x, left is +y. Body parts collide with the
     floor only (no self-collision). Euler at 0.01 s; joint damping (the PD law's D, chosen near half critical
     damping) is integrated implicitly, so it stays stable. -->
<mujoco model="ragdoll">
  <compiler angle="degree" inertiafromgeom="true"/>
  <option integrator="Euler" timestep="0.01" iterations="50" solver="Newton"/>
  <size nconmax="100" njmax="300"/>
  <default>
    <joint type="hinge" limited="true" armature="0.02" damping="10"/>
    <geom contype="2" conaffinity="1" condim="3" friction="0.8 0.1 0.1" margin="0.001" rgba="0.7 0.5 0.3 1"/>
    <motor ctrllimited="true" ctrlrange="-1 1"/>
  </default>
  <worldbody>
    <light pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" pos="0 0 0" size="60 60 0.125" contype="1" conaffinity="2" rgba="0.8 0.9 0.8 1"/>
    <body name="hips" pos="0 0 0.985">
      <joint name="root" type="free" limited="false" armature="0" damping="0"/>
      <geom name="hips" type="capsule" fromto="0 -0.1 0 0 0.1 0" size="0.09" mass="15"/>
      <body name="spine" pos="0 0 0.12">
        <joint name="spine_x" axis="1 0 0" range="-30 30" damping="40"/>
        <joint name="spine_y" axis="0 1 0" range="-40 40" damping="40"/>
        <joint name="spine_z" axis="0 0 1" range="-30 30" damping="40"/>
        <geom name="spine" type="capsule" fromto="0 -0.08 0.05 0 0.08 0.05" size="0.08" mass="10"/>
        <body name="chest" pos="0 0 0.15">
          <joint name="chest_x" axis="1 0 0" range="-30 30" damping="25"/>
          <joint name="chest_y" axis="0 1 0" range="-40 40" damping="25"/>
          <joint name="chest_z" axis="0 0 1" range="-30 30" damping="25"/>
          <geom name="chest" type="capsule" fromto="0 -0.1 0.1 0 0.1 0.1" size="0.1" mass="8"/>
          <body name="head" pos="0 0 0.25">
            <joint name="head_y" axis="0 1 0" range="-40 40" damping="3"/>
            <joint name="head_z" axis="0 0 1" range="-60 60" damping="3"/>
            <geom name="head" type="sphere" pos="0 0 0.1" size="0.1" mass="6"/>
          </body>
          <body name="armL" pos="0 0.22 0.15">
            <joint name="armL_y" axis="0 1 0" range="-120 60" damping="10"/>
            <joint name="armL_x" axis="1 0 0" range="-10 120" damping="10"/>
            <geom name="armL" type="capsule" fromto="0 0 0 0 0 -0.28" size="0.045" mass="2.5"/>
            <body name="forearmL" pos="0 0 -0.3">
              <joint name="forearmL_y" axis="0 1 0" range="-140 0" damping="4"/>
              <geom name="forearmL" type="capsule" fromto="0 0 0 0 0 -0.24" size="0.04" mass="1.5"/>
              <body name="handL" pos="0 0 -0.27">
                <geom name="handL" type="sphere" pos="0 0 -0.03" size="0.045" mass="0.5"/>
              </body>
            </body>
          </body>
          <body name="armR" pos="0 -0.22 0.15">
            <joint name="armR_y" axis="0 1 0" range="-120 60" damping="10"/>
            <joint name="armR_x" axis="1 0 0" range="-120 10" damping="10"/>
            <geom name="armR" type="capsule" fromto="0 0 0 0 0 -0.28" size="0.045" mass="2.5"/>
            <body name="forearmR" pos="0 0 -0.3">
              <joint name="forearmR_y" axis="0 1 0" range="-140 0" damping="4"/>
              <geom name="forearmR" type="capsule" fromto="0 0 0 0 0 -0.24" size="0.04" mass="1.5"/>
              <body name="handR" pos="0 0 -0.27">
                <geom name="handR" type="sphere" pos="0 0 -0.03" size="0.045" mass="0.5"/>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="thighL" pos="0 0.1 -0.05">
        <joint name="thighL_y" axis="0 1 0" range="-110 30" damping="20"/>
        <joint name="thighL_x" axis="1 0 0" range="-20 40" damping="20"/>
        <geom name="thighL" type="capsule" fromto="0 0 0 0 0 -0.38" size="0.07" mass="8"/>
        <body name="shinL" pos="0 0 -0.42">
          <joint name="shinL_y" axis="0 1 0" range="0 150" damping="15"/>
          <geom name="shinL" type="capsule" fromto="0 0 0 0 0 -0.38" size="0.05" mass="4"/>
          <body name="footL" pos="0 0 -0.45">
            <joint name="footL_y" axis="0 1 0" range="-40 40" damping="3"/>
            <joint name="footL_x" axis="1 0 0" range="-20 20" damping="3"/>
            <joint name="footL_z" axis="0 0 1" range="-20 20" damping="3"/>
            <geom name="footL" type="box" pos="0.05 0 -0.025" size="0.12 0.05 0.03" mass="1.5"/>
          </body>
        </body>
      </body>
      <body name="thighR" pos="0 -0.1 -0.05">
        <joint name="thighR_y" axis="0 1 0" range="-110 30" damping="20"/>
        <joint name="thighR_x" axis="1 0 0" range="-40 20" damping="20"/>
        <geom name="thighR" type="capsule" fromto="0 0 0 0 0 -0.38" size="0.07" mass="8"/>
        <body name="shinR" pos="0 0 -0.42">
          <joint name="shinR_y" axis="0 1 0" range="0 150" damping="15"/>
          <geom name="shinR" type="capsule" fromto="0 0 0 0 0 -0.38" size="0.05" mass="4"/>
          <body name="footR" pos="0 0 -0.45">
            <joint name="footR_y" axis="0 1 0" range="-40 40" damping="3"/>
            <joint name="footR_x" axis="1 0 0" range="-20 20" damping="3"/>
            <joint name="footR_z" axis="0 0 1" range="-20 20" damping="3"/>
            <geom name="footR" type="box" pos="0.05 0 -0.025" size="0.12 0.05 0.03" mass="1.5"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="spine_x" joint="spine_x" gear="150"/>
    <motor name="spine_y" joint="spine_y" gear="150"/>
    <motor name="spine_z" joint="spine_z" gear="150"/>
    <motor name="chest_x" joint="chest_x" gear="150"/>
    <motor name="chest_y" joint="chest_y" gear="150"/>
    <motor name="chest_z" joint="chest_z" gear="150"/>
    <motor name="head_y" joint="head_y" gear="30"/>
    <motor name="head_z" joint="head_z" gear="30"/>
    <motor name="armL_y" joint="armL_y" gear="60"/>
    <motor name="armL_x" joint="armL_x" gear="60"/>
    <motor name="forearmL_y" joint="forearmL_y" gear="40"/>
    <motor name="armR_y" joint="armR_y" gear="60"/>
    <motor name="armR_x" joint="armR_x" gear="60"/>
    <motor name="forearmR_y" joint="forearmR_y" gear="40"/>
    <motor name="thighL_y" joint="thighL_y" gear="200"/>
    <motor name="thighL_x" joint="thighL_x" gear="200"/>
    <motor name="shinL_y" joint="shinL_y" gear="150"/>
    <motor name="footL_y" joint="footL_y" gear="80"/>
    <motor name="footL_x" joint="footL_x" gear="80"/>
    <motor name="footL_z" joint="footL_z" gear="80"/>
    <motor name="thighR_y" joint="thighR_y" gear="200"/>
    <motor name="thighR_x" joint="thighR_x" gear="200"/>
    <motor name="shinR_y" joint="shinR_y" gear="150"/>
    <motor name="footR_y" joint="footR_y" gear="80"/>
    <motor name="footR_x" joint="footR_x" gear="80"/>
    <motor name="footR_z" joint="footR_z" gear="80"/>
  </actuator>
</mujoco>
