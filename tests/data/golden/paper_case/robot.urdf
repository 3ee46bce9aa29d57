<?xml version="1.0"?>
<robot name="modsynth_paper_case_3tsl_10_cubes">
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
      <origin xyz="0.09836639439906651 0 0.20988914819136523" rpy="0 0 0"/>
      <mass value="0.8569999999999999"/>
      <inertia ixx="0.005715207469078179" ixy="0" ixz="-0.003381344807467911" iyy="0.00953096846290354" iyz="-5.563109036925191e-05" izz="0.004191909243825361"/>
    </inertial>
    <visual name="link_1_parallel_link_0">
      <origin xyz="0 0 0.125" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.25"/></geometry>
      <material name="link"><color rgba="0.8 0.8 0.82 1"/></material>
    </visual>
    <collision name="link_1_parallel_link_0">
      <origin xyz="0 0 0.125" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.25"/></geometry>
    </collision>
    <visual name="link_1_perpendicular_link_1">
      <origin xyz="0.075 0 0.25" rpy="-0.5235987755982988 0 0"/>
      <geometry><box size="0.15 0.04 0.04"/></geometry>
      <material name="link"><color rgba="0.8 0.8 0.82 1"/></material>
    </visual>
    <collision name="link_1_perpendicular_link_1">
      <origin xyz="0.075 0 0.25" rpy="-0.5235987755982988 0 0"/>
      <geometry><box size="0.15 0.04 0.04"/></geometry>
    </collision>
    <visual name="link_1_actuator_2">
      <origin xyz="0.15 0 0.25" rpy="-0.5235987755982988 0 0"/>
      <geometry><cylinder radius="0.029" length="0.075"/></geometry>
      <material name="L"><color rgba="0.35 0.55 0.8 1"/></material>
    </visual>
    <collision name="link_1_actuator_2">
      <origin xyz="0.15 0 0.25" rpy="-0.5235987755982988 0 0"/>
      <geometry><cylinder radius="0.029" length="0.075"/></geometry>
    </collision>
  </link>
  <joint name="joint_2" type="continuous">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.15 0 0.25" rpy="-0.5235987755982988 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="6.8" velocity="2.1258110289290935"/>
  </joint>
  <link name="link_2">
    <inertial>
      <origin xyz="0.1603448275862069 0 0.06034482758620689" rpy="0 0 0"/>
      <mass value="0.435"/>
      <inertia ixx="0.00043358660919540226" ixy="0" ixz="-0.0010221982758620689" iyy="0.010133201551724138" iyz="5.069490505423936e-19" izz="0.009822537442528735"/>
    </inertial>
    <visual name="link_2_parallel_link_0">
      <origin xyz="0 0 0.0375" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.075"/></geometry>
      <material name="link"><color rgba="0.8 0.8 0.82 1"/></material>
    </visual>
    <collision name="link_2_parallel_link_0">
      <origin xyz="0 0 0.0375" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.075"/></geometry>
    </collision>
    <visual name="link_2_perpendicular_link_1">
      <origin xyz="0.225 0 0.075" rpy="-1.0471975511965976 0 0"/>
      <geometry><box size="0.45 0.04 0.04"/></geometry>
      <material name="link"><color rgba="0.8 0.8 0.82 1"/></material>
    </visual>
    <collision name="link_2_perpendicular_link_1">
      <origin xyz="0.225 0 0.075" rpy="-1.0471975511965976 0 0"/>
      <geometry><box size="0.45 0.04 0.04"/></geometry>
    </collision>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="link_2"/>
    <child link="tool"/>
    <origin xyz="0.45 0 0.075" rpy="-1.0471975511965976 0 0"/>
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
