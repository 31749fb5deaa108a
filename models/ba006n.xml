<!--
  Kawasaki BA006N six-axis arm, built from the modified-DH parameters of Table 1 of
  "Multi-agent deep reinforcement learning-based robotic arm assembly research" (PLOS ONE 2025).

  Each body frame is the MDH frame i: body pos/euler = Rot_x(alpha_{i-1}) Trans_x(a_{i-1})
  Rot_z(theta offset) Trans_z(d_i), and the hinge turns about the body's z axis. The joint offsets
  (theta_1 + 90 deg, theta_2 - 90 deg) live inside the body frames, so qpos = 0 is the paper's initial
  posture theta = [0 0 0 0 0 0] (Sec 5.1.1). tests/test_kinematics.py checks this file against the MDH
  product.

    link  alpha   a      theta offset  d
    1     0       0      +90           0.43
    2     -90     0.165  -90           0
    3     0       0.55   0             0
    4     -90     0.21   0             0.865
    5     +90     0      0             0
    6     -90     0      0             0.115

  Geometry is approximate (capsules along the links); masses are plausible for a 6 kg-payload arm
  (about 150 kg in all on the real robot; the moving links here total 45 kg). Arm geoms do not
  collide (contype = conaffinity = 0): only the shaft touches the hole.

  Joint limits: Kawasaki publishes no BA006N ranges in the paper; these are a documented stand-in
  taken from typical ranges of 6 kg-class six-axis arms (J1 +-165, J2 -105/+150, J3 -160/+160,
  J4 +-270, J5 +-145, J6 +-360 deg), wide enough for every hole pose of Sec 5.3.

  Servos: position actuators. Gains are set for about 100 rad/s closed-loop bandwidth on each joint
  given its reflected inertia at qpos = 0 (armature included), with near-critical joint damping, so a
  3 deg target step settles within one 0.1 s control step. Gravity compensation (gravcomp = 1) on
  every moving body: stiff servos without it sag by millimetres, which is ten times the clearance.
-->
<mujoco model="ba006n">
  <compiler angle="degree" eulerseq="xyz" autolimits="true"/>

  <default>
    <default class="link">
      <geom type="capsule" contype="0" conaffinity="0" rgba="0.85 0.85 0.82 1" group="1"/>
    </default>
    <joint type="hinge" axis="0 0 1" limited="true"/>
  </default>

  <worldbody>
    <body name="base">
      <geom class="link" type="cylinder" size="0.12 0.16" pos="0 0 0.16" mass="40" rgba="0.2 0.2 0.25 1"/>
      <body name="link1" pos="0 0 0.43" euler="0 0 90" gravcomp="1">
        <joint name="joint1" range="-165 165" damping="1760" armature="1.5"/>
        <geom class="link" fromto="0 0 -0.1 0 0 0" size="0.09" mass="12"/>
        <geom class="link" fromto="0 0 0 0.165 0 0" size="0.08" mass="6"/>
        <body name="link2" pos="0.165 0 0" euler="-90 0 -90" gravcomp="1">
          <joint name="joint2" range="-105 150" damping="3180" armature="1.5"/>
          <geom class="link" fromto="0 0 0 0.55 0 0" size="0.07" mass="10"/>
          <body name="link3" pos="0.55 0 0" gravcomp="1">
            <joint name="joint3" range="-160 160" damping="1200" armature="1.0"/>
            <geom class="link" fromto="0 0 0 0.21 0 0" size="0.065" mass="6"/>
            <geom class="link" fromto="0.21 0 0 0.21 0.75 0" size="0.055" mass="7"/>
            <body name="link4" pos="0.21 0.865 0" euler="-90 0 0" gravcomp="1">
              <joint name="joint4" range="-270 270" damping="60" armature="0.3"/>
              <geom class="link" fromto="0 0 0.05 0 0 0" size="0.05" mass="2"/>
              <body name="link5" euler="90 0 0" gravcomp="1">
                <joint name="joint5" range="-145 145" damping="62" armature="0.3"/>
                <geom class="link" fromto="0 -0.04 0 0 0.07 0" size="0.045" mass="1.5"/>
                <body name="link6" pos="0 0.115 0" euler="-90 0 0" gravcomp="1">
                  <joint name="joint6" range="-360 360" damping="20" armature="0.1"/>
                  <geom class="link" type="cylinder" size="0.04 0.006" pos="0 0 -0.006" mass="0.3"
                        rgba="0.3 0.3 0.35 1"/>
                  <!-- Tool mount: the scene builder attaches the F/T sensor and the shaft here. -->
                  <site name="flange" size="0.005"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="servo1" joint="joint1" kp="88000"/>
    <position name="servo2" joint="joint2" kp="160000"/>
    <position name="servo3" joint="joint3" kp="60000"/>
    <position name="servo4" joint="joint4" kp="3000"/>
    <position name="servo5" joint="joint5" kp="3100"/>
    <position name="servo6" joint="joint6" kp="1000"/>
  </actuator>
</mujoco>
