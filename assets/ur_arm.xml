<!-- A 6-joint spatial arm with UR5e-type geometry, built from the public standard DH parameters
     (Universal Robots, "DH parameters for calculations of kinematics and dynamics"):

       joint          d [m]    a [m]     alpha [rad]
       shoulder_pan   0.1625   0         pi/2
       shoulder_lift  0        -0.425    0
       elbow          0        -0.3922   0
       wrist_1        0.1333   0         pi/2
       wrist_2        0.0997   0         -pi/2
       wrist_3        0.0996   0         0

     Each body's frame is DH frame i-1: joint i turns about its local z axis, and the child body
     sits at Tz(d_i) Tx(a_i) Rx(alpha_i). q = 0 is the DH zero (arm stretched horizontally along
     -x). The tool site is at the flange (frame 6). det J = a2 a3 s3 s5 (a2 c2 + a3 c23 + d5 s234)
     gives the three singularities: wrist (q5 = 0), elbow (q3 = 0) and shoulder (the wrist over
     the base axis). Geometry only: kinematic use (qdot = u), masses nominal, no joint limits. -->
<mujoco model="ur_arm">
  <compiler angle="radian" autolimits="true"/>
  <!-- timestep: the actuated plant's physics step (the kinematic plant ignores it) -->
  <option timestep="0.001" gravity="0 0 0" integrator="implicitfast"/>
  <visual>
    <global offwidth="1280" offheight="720"/>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.6 0.6 0.6"/>
  </visual>
  <default>
    <joint armature="0.01"/>  <!-- rotor inertia: no joint is massless for the actuated plant -->
  </default>
  <asset>
    <!-- a plain floor: a texture costs half of each frame in software rendering -->
    <material name="grid" rgba="0.11 0.12 0.15 1" specular="0" shininess="0"/>
    <material name="link" rgba="0.85 0.87 0.9 1"/>
    <material name="joint" rgba="0.96 0.62 0.22 1"/>
  </asset>
  <worldbody>
    <light pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" pos="0 0 0" size="3 3 0.1" material="grid"/>
    <camera name="overview" pos="1.0 -1.3 1.05" xyaxes="0.6283 0.7779 0 -0.2629 0.2123 0.9412"
            fovy="50"/>
    <geom name="base" type="cylinder" pos="0 0 0.04" size="0.075 0.04" material="link"/>
    <body name="shoulder_link">
      <joint name="shoulder_pan" type="hinge" axis="0 0 1"/>
      <geom type="capsule" fromto="0 0 0.05 0 0 0.1625" size="0.06" material="joint"/>
      <body name="upper_arm_link" pos="0 0 0.1625" quat="0.70710678 0.70710678 0 0">
        <joint name="shoulder_lift" type="hinge" axis="0 0 1"/>
        <geom type="cylinder" pos="0 0 0.07" size="0.06 0.07" material="joint"/>
        <geom type="capsule" fromto="0 0 0.14 -0.425 0 0.14" size="0.05" material="link"/>
        <body name="forearm_link" pos="-0.425 0 0">
          <joint name="elbow" type="hinge" axis="0 0 1"/>
          <geom type="cylinder" pos="0 0 0.07" size="0.055 0.07" material="joint"/>
          <geom type="capsule" fromto="0 0 0.07 -0.3922 0 0.07" size="0.04" material="link"/>
          <body name="wrist_1_link" pos="-0.3922 0 0">
            <joint name="wrist_1" type="hinge" axis="0 0 1"/>
            <geom type="capsule" fromto="0 0 0.03 0 0 0.1333" size="0.045" material="joint"/>
            <body name="wrist_2_link" pos="0 0 0.1333" quat="0.70710678 0.70710678 0 0">
              <joint name="wrist_2" type="hinge" axis="0 0 1"/>
              <geom type="capsule" fromto="0 0 0 0 0 0.0997" size="0.045" material="joint"/>
              <body name="wrist_3_link" pos="0 0 0.0997" quat="0.70710678 -0.70710678 0 0">
                <joint name="wrist_3" type="hinge" axis="0 0 1"/>
                <geom type="cylinder" pos="0 0 0.07" size="0.045 0.03" material="joint"/>
                <site name="tool" pos="0 0 0.0996" size="0.02" rgba="0.9 0.3 0.1 1"/>
                <geom type="box" pos="0 0.03 0.0996" size="0.005 0.03 0.005" rgba="0.1 0.7 0.2 1"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <!-- position servos for plant: actuated (about 120 rad/s closed-loop bandwidth, critically
       damped, from the joints' inertia); the kinematic plant does not use them -->
  <actuator>
    <position name="shoulder_pan" joint="shoulder_pan" kp="4.602e+04" kv="767"/>
    <position name="shoulder_lift" joint="shoulder_lift" kp="4.398e+04" kv="733"/>
    <position name="elbow" joint="elbow" kp="7517" kv="125"/>
    <position name="wrist_1" joint="wrist_1" kp="288" kv="4.8"/>
    <position name="wrist_2" joint="wrist_2" kp="187.2" kv="3.12"/>
    <position name="wrist_3" joint="wrist_3" kp="144" kv="2.4"/>
  </actuator>
</mujoco>
