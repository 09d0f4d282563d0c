<!-- Planar 3-link arm: l1 = 1.0, l2 = 0.8, l3 = 0.6 m, joints about z, end-effector site at the
     tip. With a 2-D position task it is redundant (d = 2 < m = 3); its only position
     singularities are the configurations with all links on one line (q2, q3 in {0, pi}), e.g.
     fully stretched. Kinematic use only (qdot = u), so masses are nominal. -->
<mujoco model="three_link">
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
    <light pos="0 0 7" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" pos="0 0 -0.1" size="5 5 0.1" material="grid"/>
    <camera name="overview" pos="0 0.2 7.2" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <body name="link1">
      <joint name="j1" type="hinge" axis="0 0 1"/>
      <geom type="cylinder" size="0.07 0.06" material="joint"/>
      <geom type="capsule" fromto="0 0 0 1 0 0" size="0.04" material="link"/>
      <body name="link2" pos="1 0 0">
        <joint name="j2" type="hinge" axis="0 0 1"/>
        <geom type="cylinder" size="0.06 0.06" material="joint"/>
        <geom type="capsule" fromto="0 0 0 0.8 0 0" size="0.035" material="link"/>
        <body name="link3" pos="0.8 0 0">
          <joint name="j3" type="hinge" axis="0 0 1"/>
          <geom type="cylinder" size="0.05 0.06" material="joint"/>
          <geom type="capsule" fromto="0 0 0 0.6 0 0" size="0.03" material="link"/>
          <site name="end_effector" pos="0.6 0 0" size="0.04" rgba="0.9 0.3 0.1 1"/>
        </body>
      </body>
    </body>
  </worldbody>
  <!-- position servos for plant: actuated (about 40 rad/s closed-loop bandwidth, critically
       damped, from the joints' inertia); the kinematic plant does not use them -->
  <actuator>
    <position name="j1" joint="j1" kp="33000" kv="1700"/>
    <position name="j2" joint="j2" kp="5700" kv="290"/>
    <position name="j3" joint="j3" kp="360" kv="18"/>
  </actuator>
</mujoco>
