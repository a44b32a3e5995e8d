<mujoco model="wolf">
  <!-- This project's own planar quadruped, built from the dimensions in REFERENCE.md: torso + 4 legs of
       thigh / leg / foot, 12 hinge joints about (0, -1, 0), 12 motors of gear 100. -->
  <include file="./common/skybox.xml"/>
  <include file="./common/visual.xml"/>
  <include file="./common/materials.xml"/>

  <option timestep="0.002" integrator="RK4"/>

  <default>
    <default class="wolf">
      <joint type="hinge" axis="0 -1 0" limited="true" armature="0.01" damping="0.1" solimplimit="0 0.99 0.01"/>
      <geom type="capsule" contype="1" conaffinity="0" condim="3" friction="0.7 0.1 0.1" density="1000" material="self"/>
    </default>
    <motor ctrlrange="-1 1" ctrllimited="true" gear="100"/>
  </default>

  <worldbody>
    <geom name="floor" type="plane" conaffinity="1" pos="248 0 0" size="250 .8 .2" material="grid" zaxis="0 0 1"/>
    <body name="torso" pos="0 0 1.05" childclass="wolf">
      <light name="light" pos="0 0 2" mode="trackcom"/>
      <camera name="side" pos="0 -3 .7" euler="75 0 0" mode="trackcom"/>
      <joint name="rootz" axis="0 0 1" type="slide" limited="false" armature="0" damping="0"/>
      <joint name="rootx" axis="1 0 0" type="slide" limited="false" armature="0" damping="0"/>
      <joint name="rooty" axis="0 1 0" type="hinge" limited="false" armature="0" damping="0"/>
      <geom name="torso" fromto="-0.5 0 0 0.5 0 0" size="0.046" density="500"/>
      <geom name="neck" fromto="0.5 0 0 0.62 0 0.12" size="0.04" density="500"/>
      <geom name="head" type="sphere" pos="0.67 0 0.16" size="0.07" density="500"/>
      <body name="front_left_thigh" pos="0.5 0.1 0">
        <joint name="front_left_hip" range="-50 50"/>
        <geom name="front_left_thigh" fromto="0 0 0 0 0 -0.45" size="0.05"/>
        <body name="front_left_leg" pos="0 0 -0.45">
          <joint name="front_left_knee" range="-150 0"/>
          <geom name="front_left_leg" fromto="0 0 0 0 0 -0.5" size="0.04"/>
          <body name="front_left_foot" pos="0 0 -0.5">
            <joint name="front_left_ankle" range="-45 45"/>
            <geom name="front_left_foot" fromto="-0.13 0 0 0.26 0 0" size="0.06" friction="2 0.1 0.1"/>
          </body>
        </body>
      </body>
      <body name="front_right_thigh" pos="0.5 -0.1 0">
        <joint name="front_right_hip" range="-50 50"/>
        <geom name="front_right_thigh" fromto="0 0 0 0 0 -0.45" size="0.05"/>
        <body name="front_right_leg" pos="0 0 -0.45">
          <joint name="front_right_knee" range="-150 0"/>
          <geom name="front_right_leg" fromto="0 0 0 0 0 -0.5" size="0.04"/>
          <body name="front_right_foot" pos="0 0 -0.5">
            <joint name="front_right_ankle" range="-45 45"/>
            <geom name="front_right_foot" fromto="-0.13 0 0 0.26 0 0" size="0.06" friction="2 0.1 0.1"/>
          </body>
        </body>
      </body>
      <body name="back_left_thigh" pos="-0.5 0.1 0">
        <joint name="back_left_hip" range="-50 50"/>
        <geom name="back_left_thigh" fromto="0 0 0 0 0 -0.45" size="0.05"/>
        <body name="back_left_leg" pos="0 0 -0.45">
          <joint name="back_left_knee" range="-150 0"/>
          <geom name="back_left_leg" fromto="0 0 0 0 0 -0.5" size="0.04"/>
          <body name="back_left_foot" pos="0 0 -0.5">
            <joint name="back_left_ankle" range="-45 45"/>
            <geom name="back_left_foot" fromto="-0.13 0 0 0.26 0 0" size="0.06" friction="2 0.1 0.1"/>
          </body>
        </body>
      </body>
      <body name="back_right_thigh" pos="-0.5 -0.1 0">
        <joint name="back_right_hip" range="-50 50"/>
        <geom name="back_right_thigh" fromto="0 0 0 0 0 -0.45" size="0.05"/>
        <body name="back_right_leg" pos="0 0 -0.45">
          <joint name="back_right_knee" range="-150 0"/>
          <geom name="back_right_leg" fromto="0 0 0 0 0 -0.5" size="0.04"/>
          <body name="back_right_foot" pos="0 0 -0.5">
            <joint name="back_right_ankle" range="-45 45"/>
            <geom name="back_right_foot" fromto="-0.13 0 0 0.26 0 0" size="0.06" friction="2 0.1 0.1"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <sensor>
    <subtreelinvel name="torso_subtreelinvel" body="torso"/>
  </sensor>

  <actuator>
    <motor name="front_left_hip" joint="front_left_hip"/>
    <motor name="front_left_knee" joint="front_left_knee"/>
    <motor name="front_left_ankle" joint="front_left_ankle"/>
    <motor name="front_right_hip" joint="front_right_hip"/>
    <motor name="front_right_knee" joint="front_right_knee"/>
    <motor name="front_right_ankle" joint="front_right_ankle"/>
    <motor name="back_left_hip" joint="back_left_hip"/>
    <motor name="back_left_knee" joint="back_left_knee"/>
    <motor name="back_left_ankle" joint="back_left_ankle"/>
    <motor name="back_right_hip" joint="back_right_hip"/>
    <motor name="back_right_knee" joint="back_right_knee"/>
    <motor name="back_right_ankle" joint="back_right_ankle"/>
  </actuator>
</mujoco>
