<?xml version="1.0"?>
<!-- Single-link pendulum: a point-like bob (m = 10 kg) at l = 0.5 m on a massless rod,
     hinged about the y axis. theta = 0 hangs straight down; the gravity torque is m g l sin(theta).
     The bob's own inertia (1e-4 kg m^2) keeps the inertia tensor positive definite.
     Written for energyopt's closed-form tests. -->
<robot name="pendulum">
  <link name="world"/>
  <link name="rod">
    <inertial>
      <origin xyz="0 0 -0.5" rpy="0 0 0"/>
      <mass value="10.0"/>
      <inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/>
    </inertial>
  </link>
  <link name="tip"/>
  <joint name="hinge" type="revolute">
    <parent link="world"/>
    <child link="rod"/>
    <origin xyz="0 0 1.0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.2" upper="3.2" effort="200" velocity="10"/>
  </joint>
  <joint name="rod-tip" type="fixed">
    <parent link="rod"/>
    <child link="tip"/>
    <origin xyz="0 0 -0.5" rpy="0 0 0"/>
  </joint>
</robot>
