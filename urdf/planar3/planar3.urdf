<?xml version="1.0"?>
<!--
  planar3: the planar three-link arm of de Groot, Valk and Keviczky (2023)
  and their MATLAB code (oscardegroot/IDA-PBC-Matlab), written for nhpbc.
  The arm moves in the x-z plane of its base (the paper's x-y plane, gravity
  along -z). Every link: length 0.5 m, mass 2 kg, centre of mass mid-link,
  inertia 0.05 kg m^2 about the joint axis (y) through the centre of mass.
  q = 0 points every link along +z (the paper's +y); a positive angle turns
  towards +x (the paper's clockwise): joint angles are the paper's.
  Numbers and conventions: README.md.
-->
<robot name="planar3">
  <material name="planar3_grey"><color rgba="0.45 0.45 0.48 1.0"/></material>
  <material name="planar3_blue"><color rgba="0.15 0.35 0.75 1.0"/></material>
  <material name="planar3_orange"><color rgba="0.95 0.55 0.10 1.0"/></material>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <visual>
      <geometry><box size="0.08 0.08 0.04"/></geometry>
      <material name="planar3_grey"/>
    </visual>
    <collision>
      <geometry><box size="0.08 0.08 0.04"/></geometry>
    </collision>
  </link>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.2" upper="6.2" effort="200" velocity="10"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0 0 0.25" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.0001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.25" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.5"/></geometry>
      <material name="planar3_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.25" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.5"/></geometry>
    </collision>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.2" upper="6.2" effort="200" velocity="10"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0 0 0.25" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.0001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.25" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.5"/></geometry>
      <material name="planar3_orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.25" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.5"/></geometry>
    </collision>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-6.2" upper="6.2" effort="200" velocity="10"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0 0 0.25" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.0001"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.25" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.5"/></geometry>
      <material name="planar3_blue"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.25" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.5"/></geometry>
    </collision>
  </link>
  <joint name="ee_joint" type="fixed">
    <parent link="link3"/>
    <child link="ee_link"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/>
  </joint>
  <link name="ee_link"/>
</robot>
