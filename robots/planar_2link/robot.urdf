<?xml version="1.0"?>
<!-- Two-link planar arm in the vertical x-z plane, both joints about y.
     Link 1: 0.5 m, 8 kg, centre of mass at 0.25 m; link 2: 0.4 m, 4 kg, centre of mass at 0.2 m.
     Uniform rods: I = m L^2 / 12 about the centre of mass. q = 0: both links point along +x.
     Written for energyopt's tests (closed-form two-link dynamics). -->
<robot name="planar_2link">
  <link name="world"/>
  <link name="link_1">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="8.0"/>
      <inertia ixx="1e-3" ixy="0" ixz="0" iyy="0.16666666666666666" iyz="0" izz="0.16666666666666666"/>
    </inertial>
  </link>
  <link name="link_2">
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="1e-3" ixy="0" ixz="0" iyy="0.05333333333333334" iyz="0" izz="0.05333333333333334"/>
    </inertial>
  </link>
  <link name="tool"/>
  <joint name="shoulder" type="revolute">
    <parent link="world"/>
    <child link="link_1"/>
    <origin xyz="0 0 1.0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.2" upper="3.2" effort="300" velocity="4"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.0" upper="3.0" effort="150" velocity="5"/>
  </joint>
  <joint name="elbow-tool" type="fixed">
    <parent link="link_2"/>
    <child link="tool"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
  </joint>
</robot>
