<?xml version="1.0"?>
<!-- Single-axis flywheel: a steel disc on a vertical shaft. Pure inertia: the rotation axis is
     parallel to gravity and the centre of mass lies on it, so gravity does no work.
     Disc: m = 20 kg, r = 0.2 m -> Izz = m r^2 / 2 = 0.4 kg m^2. Written for energyopt's closed-form tests. -->
<robot name="flywheel">
  <link name="world"/>
  <link name="disc">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="20.0"/>
      <inertia ixx="0.25" ixy="0" ixz="0" iyy="0.25" iyz="0" izz="0.4"/>
    </inertial>
  </link>
  <joint name="shaft" type="revolute">
    <parent link="world"/>
    <child link="disc"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1000" upper="1000" effort="200" velocity="20"/>
  </joint>
</robot>
