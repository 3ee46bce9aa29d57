<?xml version="1.0"?>
<robot name="modsynth_cobra_simple_PTP_3">
  <link name="world"/>
  <joint name="base_mount" type="fixed">
    <parent link="world"/>
    <child link="base_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.497"/>
      <inertia ixx="0.0003374629999999999" ixy="0" ixz="0" iyy="0.0003374629999999999" iyz="0" izz="0.00020898850000000002"/>
    </inertial>
    <visual name="base_link_actuator_0">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.029" length="0.075"/></geometry>
      <material name="L"><color rgba="0.35 0.55 0.8 1"/></material>
    </visual>
    <collision name="base_link_actuator_0">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.029" length="0.075"/></geometry>
    </collision>
  </link>
  <joint name="joint_1" type="continuous">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="6.8" velocity="2.1258110289290935"/>
  </joint>
  <link name="link_1">
    <inertial>
      <origin xyz="0.1613958560523446 0 0.2125136314067612" rpy="0 0 0"/>
      <mass value="0.9169999999999999"/>
      <inertia ixx="0.005863799079607416" ixy="0" ixz="-0.005547982551799346" iyy="0.016829987883860417" iyz="7.866794259852827e-21" izz="0.011607298804253"/>
    </inertial>
    <visual name="link_1_parallel_link_0">
      <origin xyz="0 0 0.125" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.25"/></geometry>
      <material name="link"><color rgba="0.8 0.8 0.82 1"/></material>
    </visual>
    <collision name="link_1_parallel_link_0">
      <origin xyz="0 0 0.125" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.25"/></geometry>
    </collision>
    <visual name="link_1_perpendicular_link_1">
      <origin xyz="0.125 0 0.25" rpy="1.5707963267948966 0 0"/>
      <geometry><box size="0.25 0.05 0.05"/></geometry>
      <material name="link"><color rgba="0.8 0.8 0.82 1"/></material>
    </visual>
    <collision name="link_1_perpendicular_link_1">
      <origin xyz="0.125 0 0.25" rpy="1.5707963267948966 0 0"/>
      <geometry><box size="0.25 0.05 0.05"/></geometry>
    </collision>
    <visual name="link_1_actuator_2">
      <origin xyz="0.25 0 0.25" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.029" length="0.075"/></geometry>
      <material name="L"><color rgba="0.35 0.55 0.8 1"/></material>
    </visual>
    <collision name="link_1_actuator_2">
      <origin xyz="0.25 0 0.25" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.029" length="0.075"/></geometry>
    </collision>
  </link>
  <joint name="joint_2" type="continuous">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.25 0 0.25" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="6.8" velocity="2.1258110289290935"/>
  </joint>
  <link name="link_2">
    <inertial>
      <origin xyz="0 0 0.1648493543758967" rpy="0 0 0"/>
      <mass value="0.697"/>
      <inertia ixx="0.0034057855155428026" ixy="0" ixz="0" iyy="0.0032773110155428025" iyz="7.866794259852829e-21" izz="0.0004209688333333333"/>
    </inertial>
    <visual name="link_2_parallel_link_0">
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.2"/></geometry>
      <material name="link"><color rgba="0.8 0.8 0.82 1"/></material>
    </visual>
    <collision name="link_2_parallel_link_0">
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.2"/></geometry>
    </collision>
    <visual name="link_2_actuator_1">
      <origin xyz="0 0 0.2" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.029" length="0.075"/></geometry>
      <material name="L"><color rgba="0.35 0.55 0.8 1"/></material>
    </visual>
    <collision name="link_2_actuator_1">
      <origin xyz="0 0 0.2" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.029" length="0.075"/></geometry>
    </collision>
  </link>
  <joint name="joint_3" type="continuous">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 0 0.2" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="6.8" velocity="2.1258110289290935"/>
  </joint>
  <link name="link_3">
    <inertial>
      <origin xyz="0.041025641025641026 0 0.16185897435897437" rpy="0 0 0"/>
      <mass value="0.39"/>
      <inertia ixx="0.003772582243589743" ixy="0" ixz="-0.0014102564102564104" iyy="0.005216171987179488" iyz="1.506072490697968e-36" izz="0.0016062622435897439"/>
    </inertial>
    <visual name="link_3_parallel_link_0">
      <origin xyz="0 0 0.125" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.25"/></geometry>
      <material name="link"><color rgba="0.8 0.8 0.82 1"/></material>
    </visual>
    <collision name="link_3_parallel_link_0">
      <origin xyz="0 0 0.125" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.25"/></geometry>
    </collision>
    <visual name="link_3_perpendicular_link_1">
      <origin xyz="0.1 0 0.25" rpy="1.5707963267948966 0 0"/>
      <geometry><box size="0.2 0.05 0.05"/></geometry>
      <material name="link"><color rgba="0.8 0.8 0.82 1"/></material>
    </visual>
    <collision name="link_3_perpendicular_link_1">
      <origin xyz="0.1 0 0.25" rpy="1.5707963267948966 0 0"/>
      <geometry><box size="0.2 0.05 0.05"/></geometry>
    </collision>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="link_3"/>
    <child link="tool"/>
    <origin xyz="0.2 0 0.25" rpy="1.5707963267948966 0 0"/>
  </joint>
  <link name="tool">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.12"/>
      <inertia ixx="1.975e-05" ixy="0" ixz="0" iyy="1.975e-05" iyz="0" izz="3.7500000000000003e-05"/>
    </inertial>
    <visual name="tool_tool_flange_0">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="0.01"/></geometry>
      <material name="L"><color rgba="0.35 0.55 0.8 1"/></material>
    </visual>
    <collision name="tool_tool_flange_0">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.025" length="0.01"/></geometry>
    </collision>
  </link>
  <joint name="payload_joint" type="fixed">
    <parent link="tool"/>
    <child link="payload"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="payload">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
</robot>
