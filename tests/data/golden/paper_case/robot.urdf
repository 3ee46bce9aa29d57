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
      <origin xyz="0.11633064516129034 0 0.34359879032258067" rpy="0 0 0"/>
      <mass value="0.9919999999999999"/>
      <inertia ixx="0.019464745318548388" ixy="0" ixz="-0.009393699596774196" iyy="0.027903714366935485" iyz="-7.866794259852826e-21" izz="0.009043829048387098"/>
    </inertial>
    <visual name="link_1_parallel_link_0">
      <origin xyz="0 0 0.2125" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.425"/></geometry>
      <material name="link"><color rgba="0.8 0.8 0.82 1"/></material>
    </visual>
    <collision name="link_1_parallel_link_0">
      <origin xyz="0 0 0.2125" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.425"/></geometry>
    </collision>
    <visual name="link_1_perpendicular_link_1">
      <origin xyz="0.1 0 0.425" rpy="-1.5707963267948966 0 0"/>
      <geometry><box size="0.2 0.04 0.04"/></geometry>
      <material name="link"><color rgba="0.8 0.8 0.82 1"/></material>
    </visual>
    <collision name="link_1_perpendicular_link_1">
      <origin xyz="0.1 0 0.425" rpy="-1.5707963267948966 0 0"/>
      <geometry><box size="0.2 0.04 0.04"/></geometry>
    </collision>
    <visual name="link_1_actuator_2">
      <origin xyz="0.2 0 0.425" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.029" length="0.075"/></geometry>
      <material name="L"><color rgba="0.35 0.55 0.8 1"/></material>
    </visual>
    <collision name="link_1_actuator_2">
      <origin xyz="0.2 0 0.425" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.029" length="0.075"/></geometry>
    </collision>
  </link>
  <joint name="joint_2" type="continuous">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.2 0 0.425" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit effort="6.8" velocity="2.1258110289290935"/>
  </joint>
  <link name="link_2">
    <inertial>
      <origin xyz="0.04525862068965517 0 0.19482758620689655" rpy="0 0 0"/>
      <mass value="0.43500000000000005"/>
      <inertia ixx="0.0057942504022988495" ixy="0" ixz="-0.002070581896551724" iyy="0.00783301297413793" iyz="3.519239599077217e-20" izz="0.0021616850718390803"/>
    </inertial>
    <visual name="link_2_parallel_link_0">
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.3"/></geometry>
      <material name="link"><color rgba="0.8 0.8 0.82 1"/></material>
    </visual>
    <collision name="link_2_parallel_link_0">
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.3"/></geometry>
    </collision>
    <visual name="link_2_perpendicular_link_1">
      <origin xyz="0.1125 0 0.3" rpy="1.0471975511965976 0 0"/>
      <geometry><box size="0.225 0.04 0.04"/></geometry>
      <material name="link"><color rgba="0.8 0.8 0.82 1"/></material>
    </visual>
    <collision name="link_2_perpendicular_link_1">
      <origin xyz="0.1125 0 0.3" rpy="1.0471975511965976 0 0"/>
      <geometry><box size="0.225 0.04 0.04"/></geometry>
    </collision>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="link_2"/>
    <child link="tool"/>
    <origin xyz="0.225 0 0.3" rpy="1.0471975511965976 0 0"/>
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
