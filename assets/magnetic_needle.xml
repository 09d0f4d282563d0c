<!-- Magnetic suturing needle in a 35 mm dish, four coils around it (the paper's Section IV.B).
     The needle moves in the plane on slide x, slide y and hinge z joints; their damping models
     the viscous coefficients c_t, c_r and is overwritten from the scenario. Coil currents become
     a force and torque on the needle body each physics step (xfrc_applied). The coil bodies are
     moved to the scenario's coil positions at load time. Units: m, kg, s. -->
<mujoco model="magnetic_needle">
  <compiler angle="radian"/>
  <option timestep="0.001" gravity="0 0 0" integrator="implicitfast"/>
  <visual>
    <global offwidth="1280" offheight="720"/>
    <headlight ambient="0.5 0.5 0.5" diffuse="0.5 0.5 0.5"/>
    <map znear="0.001"/>
  </visual>
  <asset>
    <material name="dish" rgba="0.85 0.9 0.95 1"/>
    <material name="table" rgba="0.35 0.35 0.38 1"/>
    <material name="coil" rgba="0.6 0.6 0.6 1"/>
    <material name="needle" rgba="0.22 0.22 0.27 1" specular="0.6"/>
  </asset>
  <worldbody>
    <light pos="0 0 0.5" dir="0 0 -1" directional="true"/>
    <geom name="table" type="plane" pos="0 0 -0.004" size="0.2 0.2 0.01" material="table"/>
    <geom name="dish" type="cylinder" pos="0 0 -0.003" size="0.0175 0.0015" material="dish"
          contype="0" conaffinity="0"/>
    <camera name="overview" pos="0 0 0.15" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <camera name="dish" pos="0 0 0.047" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <!-- coil bodies: placed and oriented from the scenario; axis = local z -->
    <body name="coil0" pos="0.08 0 0"><geom name="coil0" type="cylinder" size="0.03 0.015" material="coil" contype="0" conaffinity="0"/></body>
    <body name="coil1" pos="0 0.08 0"><geom name="coil1" type="cylinder" size="0.03 0.015" material="coil" contype="0" conaffinity="0"/></body>
    <body name="coil2" pos="-0.08 0 0"><geom name="coil2" type="cylinder" size="0.03 0.015" material="coil" contype="0" conaffinity="0"/></body>
    <body name="coil3" pos="0 -0.08 0"><geom name="coil3" type="cylinder" size="0.03 0.015" material="coil" contype="0" conaffinity="0"/></body>
    <body name="needle">
      <joint name="x" type="slide" axis="1 0 0" damping="0.151"/>
      <joint name="y" type="slide" axis="0 1 0" damping="0.151"/>
      <joint name="theta" type="hinge" axis="0 0 1" damping="7e-7"/>
      <!-- NdFeB rod, 18 mm long, radius 0.8 mm; its magnetic moment points along +x -->
      <geom name="needle" type="capsule" fromto="-0.0082 0 0 0.0082 0 0" size="0.0008"
            density="7500" material="needle" contype="0" conaffinity="0"/>
      <geom name="needle_tip" type="sphere" pos="0.0082 0 0" size="0.0011" rgba="0.85 0.2 0.2 1"
            mass="0" contype="0" conaffinity="0"/>
    </body>
    <body name="ghost" mocap="true">
      <geom name="ghost" type="capsule" fromto="-0.0082 0 0 0.0082 0 0" size="0.0008"
            rgba="0.4 0.4 0.4 0.35" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
</mujoco>
