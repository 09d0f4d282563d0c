<!-- Planar 2-link arm of the paper's Section IV.A: l1 = l2 = 1 m, joints about z, end-effector
     site at the tip. Kinematic use only (qdot = u), so masses are nominal. -->
<mujoco model="two_link">
  <compiler angle="radian"/>
  <!-- timestep: the actuated plant's physics step (the kinematic plant ignores it) -->
  <option timestep="0.001" gravity="0 0 0" integrator="implicitfast"/>
  <visual>
    <global offwidth="1280" offheight="720"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.6 0.6 0.6"/>
  </visual>
  <asset>
    <!-- a plain floor: a texture costs half of each frame in software rendering -->
    <material name="grid" rgba="0.11 0.12 0.15 1" specular="0" shininess="0"/>
    <material name="link" rgba="0.96 0.62 0.22 1"/>
    <material name="joint" rgba="0.88 0.88 0.9 1"/>
  </asset>
  <worldbody>
    <light pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" pos="0 0 -0.1" size="4 4 0.1" material="grid"/>
    <camera name="overview" pos="0 0.1 5.8" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <body name="link1">
      <joint name="shoulder" type="hinge" axis="0 0 1"/>
      <geom type="cylinder" size="0.07 0.06" material="joint"/>
      <geom type="capsule" fromto="0 0 0 1 0 0" size="0.04" material="link"/>
      <body name="link2" pos="1 0 0">
        <joint name="elbow" type="hinge" axis="0 0 1"/>
        <geom type="cylinder" size="0.06 0.06" material="joint"/>
        <geom type="capsule" fromto="0 0 0 1 0 0" size="0.035" material="link"/>
        <site name="end_effector" pos="1 0 0" size="0.04" rgba="0.9 0.3 0.1 1"/>
      </body>
    </body>
  </worldbody>
  <!-- position servos for plant: actuated (about 40 rad/s closed-loop bandwidth, critically
       damped, from the joints' inertia); the kinematic plant does not use them -->
  <actuator>
    <position name="shoulder" joint="shoulder" kp="20000" kv="1000"/>
    <position name="elbow" joint="elbow" kp="2200" kv="110"/>
  </actuator>
</mujoco>
