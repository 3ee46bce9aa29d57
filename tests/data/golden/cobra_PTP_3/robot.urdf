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
      <origin xyz="0.2824833702882484 0 0.06793237250554322" rpy="0 0 0"/>
      <mass value="0.902"/>
      <inertia ixx="0.0008594202080561716" ixy="0" ixz="-0.0018008314855875833" iyy="0.0232776574586105" iyz="0" izz="0.022796148250554323"/>
    </inertial>
    <visual name="link_1_parallel_link_0">
      <origin xyz="0 0 0.0375" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.075"/></geometry>
      <material name="link"><color rgba="0.8 0.8 0.82 1"/></material>
    </visual>
    <collision name="link_1_parallel_link_0">
      <origin xyz="0 0 0.0375" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.075"/></geometry>
    </collision>
    <visual name="link_1_perpendicular_link_1">
      <origin xyz="0.2 0 0.075" rpy="0 0 0"/>
      <geometry><box size="0.4 0.05 0.05"/></geometry>
      <material name="link"><color rgba="0.8 0.8 0.82 1"/></material>
    </visual>
    <collision name="link_1_perpendicular_link_1">
      <origin xyz="0.2 0 0.075" rpy="0 0 0"/>
      <geometry><box size="0.4 0.05 0.05"/></geometry>
    </collision>
    <visual name="link_1_actuator_2">
      <origin xyz="0.4 0 0.075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.029" length="0.075"/></geometry>
      <material name="L"><color rgba="0.35 0.55 0.8 1"/></material>
    </visual>
    <collision name="link_1_actuator_2">
      <origin xyz="0.4 0 0.075" rpy="0 0 0"/>
      <geometry><cylinder radius="0.029" length="0.075"/></geometry>
    </collision>
  </link>
  <joint name="joint_2" type="continuous">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.4 0 0.075" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="6.8" velocity="2.1258110289290935"/>
  </joint>
  <link name="link_2">
    <inertial>
      <origin xyz="0.13705463182897862 0 0.1510985748218527" rpy="0 0 0"/>
      <mass value="0.842"/>
      <inertia ixx="0.0027901268182897857" ixy="0" ixz="-0.002758224465558194" iyy="0.008825547805225657" iyz="7.86679425985283e-21" izz="0.006645280986935868"/>
    </inertial>
    <visual name="link_2_parallel_link_0">
      <origin xyz="0 0 0.0875" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.175"/></geometry>
      <material name="link"><color rgba="0.8 0.8 0.82 1"/></material>
    </visual>
    <collision name="link_2_parallel_link_0">
      <origin xyz="0 0 0.0875" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.175"/></geometry>
    </collision>
    <visual name="link_2_perpendicular_link_1">
      <origin xyz="0.1 0 0.175" rpy="1.5707963267948966 0 0"/>
      <geometry><box size="0.2 0.05 0.05"/></geometry>
      <material name="link"><color rgba="0.8 0.8 0.82 1"/></material>
    </visual>
    <collision name="link_2_perpendicular_link_1">
      <origin xyz="0.1 0 0.175" rpy="1.5707963267948966 0 0"/>
      <geometry><box size="0.2 0.05 0.05"/></geometry>
    </collision>
    <visual name="link_2_actuator_2">
      <origin xyz="0.2 0 0.175" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.029" length="0.075"/></geometry>
      <material name="L"><color rgba="0.35 0.55 0.8 1"/></material>
    </visual>
    <collision name="link_2_actuator_2">
      <origin xyz="0.2 0 0.175" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.029" length="0.075"/></geometry>
    </collision>
  </link>
  <joint name="joint_3" type="continuous">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0.2 0 0.175" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="6.8" velocity="2.1258110289290935"/>
  </joint>
  <link name="link_3">
    <inertial>
      <origin xyz="0.02728494623655914 0 0.24301075268817207" rpy="0 0 0"/>
      <mass value="0.46499999999999997"/>
      <inertia ixx="0.010554714946236561" ixy="0" ixz="-0.001991801075268817" iyy="0.011658537190860217" iyz="-8.150654978094626e-37" izz="0.0012977447446236555"/>
    </inertial>
    <visual name="link_3_parallel_link_0">
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.4"/></geometry>
      <material name="link"><color rgba="0.8 0.8 0.82 1"/></material>
    </visual>
    <collision name="link_3_parallel_link_0">
      <origin xyz="0 0 0.2" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.4"/></geometry>
    </collision>
    <visual name="link_3_perpendicular_link_1">
      <origin xyz="0.0875 0 0.4" rpy="1.5707963267948966 0 0"/>
      <geometry><box size="0.175 0.05 0.05"/></geometry>
      <material name="link"><color rgba="0.8 0.8 0.82 1"/></material>
    </visual>
    <collision name="link_3_perpendicular_link_1">
      <origin xyz="0.0875 0 0.4" rpy="1.5707963267948966 0 0"/>
      <geometry><box size="0.175 0.05 0.05"/></geometry>
    </collision>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="link_3"/>
    <child link="tool"/>
    <origin xyz="0.175 0 0.4" rpy="1.5707963267948966 0 0"/>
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
