<?xml version="1.0" encoding="UTF-8"?>
<!-- A robot cell: the KUKA KR10 R1100-2 of robots/kr10_r1100_2/robot.urdf (KUKA's description, values
     verbatim, Apache-2.0: see LICENSE and NOTICE) plus a rotary indexing table and a turnover unit added by energyopt.
     Used by studies/dc_bus_sharing and studies/cell_sequencing to put drives of different kinds on one DC link. -->
<robot name="kr10_cell">
  <link name="world" />
  <link name="base" />
  <link name="base_link">
    <inertial>
      <inertia ixx="0.16209200415615" ixy="0.0" ixz="0.0" iyy="0.10881181598555635" iyz="0.0" izz="0.18461591505869543" />
      <mass value="1.6916E1" />
      <origin rpy="1.6165592773339865 -1.221289277333065 3.10031147437779" xyz="-0.03713348309292976 2.6602033577676952E-5 0.10863850792149446" />
    </inertial>
  </link>
  <link name="flange" />
  <link name="link_1">
    <inertial>
      <inertia ixx="0.07406183855390856" ixy="0.0" ixz="0.0" iyy="0.0890478351825312" iyz="0.0" izz="0.11039570662759428" />
      <mass value="8.416E0" />
      <origin rpy="1.304519343134156 -0.9428616016893944 -1.4226510948637578" xyz="0.00641040874524715 -0.016268053707224336 -0.1065889377376426" />
    </inertial>
  </link>
  <link name="link_2">
    <inertial>
      <inertia ixx="0.8751595055066256" ixy="0.0" ixz="0.0" iyy="0.09215049446198954" iyz="0.0" izz="0.9157117764876714" />
      <mass value="1.78369E1" />
      <origin rpy="1.9524873827550724 -1.5422358773344043 -0.3902815673307255" xyz="0.19116013376763902 -0.004651344123698628 -0.07520541854245974" />
    </inertial>
  </link>
  <link name="link_3">
    <inertial>
      <inertia ixx="0.04469381119929391" ixy="0.0" ixz="0.0" iyy="0.018969508933922692" iyz="0.0" izz="0.049841258688590774" />
      <mass value="6.0749999999999993E0" />
      <origin rpy="-2.6769303684105967 -1.3218958593098697 1.186092026720268" xyz="0.043861069958847754 -0.012506995884773666 -0.06825142386831277" />
    </inertial>
  </link>
  <link name="link_4">
    <inertial>
      <inertia ixx="0.012301413884477554" ixy="0.0" ixz="0.0" iyy="0.0846961219331944" iyz="0.0" izz="0.08739834186747328" />
      <mass value="5.162380706E0" />
      <origin rpy="-2.228094247436686 -1.5326119469267911 2.179783954730353" xyz="0.0013191433102012265 0.008607757626765767 -0.14098161935749576" />
    </inertial>
  </link>
  <link name="link_5">
    <inertial>
      <inertia ixx="0.0017317756133102906" ixy="0.0" ixz="0.0" iyy="0.0022195008054406813" iyz="0.0" izz="0.0024670900554429774" />
      <mass value="1.6128E0" />
      <origin rpy="1.5678987149027706 -0.8611716764868321 -3.100280255900495" xyz="0.009320696924603177 7.83482142857143E-4 -0.026462549603174602" />
    </inertial>
  </link>
  <link name="link_6">
    <inertial>
      <inertia ixx="1.83698267603013E-4" ixy="0.0" ixz="0.0" iyy="1.8213621766783165E-4" iyz="0.0" izz="2.9589000000000004E-4" />
      <mass value="7.34E-1" />
      <origin rpy="0.0 -0.0 1.2234271886965395" xyz="0.0 0.0 -0.011764604904632152" />
    </inertial>
  </link>
  <link name="tool0" />
  <joint name="base_link-base" type="fixed">
    <child link="base" />
    <parent link="base_link" />
  </joint>
  <joint name="joint_1" type="revolute">
    <axis xyz="0.0 0.0 1.0" />
    <child link="link_1" />
    <limit effort="2.8836E2" lower="-2.967059725E0" upper="2.967059725E0" velocity="5.23598775598299E0" />
    <origin rpy="3.141592653589793 -0.0 0.0" xyz="0.0 0.0 0.20800000000000002" />
    <parent link="base_link" />
  </joint>
  <joint name="joint_2" type="revolute">
    <axis xyz="0.0 0.0 1.0" />
    <child link="link_2" />
    <limit effort="3.1199661990909851E2" lower="-3.316125575E0" upper="7.853981625E-1" velocity="3.92699081698724E0" />
    <origin rpy="1.5707963267948966 -0.0 0.0" xyz="0.025 -0.0907 -0.192" />
    <parent link="link_1" />
  </joint>
  <joint name="joint_3" type="revolute">
    <axis xyz="0.0 0.0 1.0" />
    <child link="link_3" />
    <limit effort="1.1975898206876661E2" lower="-2.0943951E0" upper="2.72271363E0" velocity="5.75958653158129E0" />
    <origin rpy="0.0 -0.0 0.0" xyz="0.56 0.0 -0.004200000000000001" />
    <parent link="link_2" />
  </joint>
  <joint name="joint_4" type="revolute">
    <axis xyz="0.0 0.0 1.0" />
    <child link="link_4" />
    <limit effort="4.6080276297203334E1" lower="-3.2288591125E0" upper="3.2288591125E0" velocity="6.28318530717959E0" />
    <origin rpy="1.5707963267948966 -0.0 -1.5707963267948966" xyz="0.196 -0.025 -0.08650000000000001" />
    <parent link="link_3" />
  </joint>
  <joint name="joint_5" type="revolute">
    <axis xyz="0.0 0.0 1.0" />
    <child link="link_5" />
    <limit effort="4.1613521240808865E1" lower="-2.0943951E0" upper="2.0943951E0" velocity="6.28318530717959E0" />
    <origin rpy="0.0 1.5707963267948966 1.5707963267948966" xyz="0.0 0.0505 -0.319" />
    <parent link="link_4" />
  </joint>
  <joint name="joint_6" type="revolute">
    <axis xyz="0.0 0.0 1.0" />
    <child link="link_6" />
    <limit effort="2.8038609999999991E1" lower="-6.108652375E0" upper="6.108652375E0" velocity="7.55727566113545E0" />
    <origin rpy="1.5707963267948966 -0.0 -1.5707963267948966" xyz="0.0615 0.0 -0.0505" />
    <parent link="link_5" />
  </joint>
  <joint name="link6-flange" type="fixed">
    <child link="flange" />
    <origin rpy="0.0 1.5707963267948966 0.0" xyz="0.0 0.0 -0.0285" />
    <parent link="link_6" />
  </joint>
  <joint name="link6-tool0" type="fixed">
    <child link="tool0" />
    <origin rpy="3.141592653589793 1.2246467991473532E-16 3.141592653589793" xyz="0.0 0.0 -0.0285" />
    <parent link="link_6" />
  </joint>
  <joint name="world-base_link" type="fixed">
    <parent link="world" />
    <child link="base_link" />
    <origin xyz="0 0 0" rpy="0 0 0" />
  </joint>

  <!-- Rotary indexing table beside the robot (energyopt addition, not KUKA data): a steel plate
       with fixtures, 40 kg, r = 0.35 m, on a vertical axis 1.0 m in front of the robot base.
       Izz = m r^2 / 2 = 2.45 kg m^2, Ixx = Iyy = m r^2 / 4 (thin disc). -->
  <link name="table_plate">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="40.0"/>
      <inertia ixx="1.225" ixy="0" ixz="0" iyy="1.225" iyz="0" izz="2.45"/>
    </inertial>
  </link>
  <joint name="table" type="revolute">
    <parent link="world"/>
    <child link="table_plate"/>
    <origin xyz="1.0 0 0.4" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-100" upper="100" effort="500" velocity="15"/>
  </joint>

  <!-- Turnover unit beside the table (energyopt addition, not KUKA data): a fork that flips a part
       holder about a horizontal axis, 12 kg with its centre of mass 0.25 m from the axis, 0.8 m behind the
       robot base. Thin-rod inertia about the centre of mass, m l^2 / 12 with l = 0.5 m, plus a 0.05 kg m^2 hub. -->
  <link name="turnover_fork">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="12.0"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.3" iyz="0" izz="0.3"/>
    </inertial>
  </link>
  <joint name="turnover" type="revolute">
    <parent link="world"/>
    <child link="turnover_fork"/>
    <origin xyz="-0.8 0 0.6" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.2" upper="3.2" effort="400" velocity="6"/>
  </joint>
</robot>
