<?xml version="1.0"?>
<!--
  A 1 kg class (450 mm motor-to-motor) X-configuration quadrotor, written for this project.
  Thrust and moment coefficients, rotor speed limit and thrust-to-weight are in the sidecar
  quadrotor.json; every number is documented in assets/robots/README.md.
  Frames: x forward, y left, z up. The camera optical frame is z forward, x right, y down.
-->
<robot name="quadrotor">
  <material name="quad_dark"><color rgba="0.15 0.15 0.17 1"/></material>
  <material name="quad_prop"><color rgba="0.8 0.8 0.8 0.6"/></material>
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.011" ixy="0" ixz="0" iyy="0.011" iyz="0" izz="0.021"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.12 0.12 0.05"/></geometry>
      <material name="quad_dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.12 0.12 0.05"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0.7853981633974483"/>
      <geometry><box size="0.45 0.02 0.015"/></geometry>
      <material name="quad_dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0.7853981633974483"/>
      <geometry><box size="0.45 0.02 0.015"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 -0.7853981633974483"/>
      <geometry><box size="0.45 0.02 0.015"/></geometry>
      <material name="quad_dark"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 -0.7853981633974483"/>
      <geometry><box size="0.45 0.02 0.015"/></geometry>
    </collision>
  </link>
  <!-- rotor_0: front-left, counter-clockwise (seen from above); propeller disc radius 0.127 m (10 inch). -->
  <link name="rotor_0">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.127" length="0.005"/></geometry>
      <material name="quad_prop"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.127" length="0.005"/></geometry>
    </collision>
  </link>
  <joint name="rotor_0_joint" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_0"/>
    <origin xyz="0.15909902576697318 0.15909902576697318 0.03" rpy="0 0 0"/>
  </joint>
  <!-- rotor_1: rear-left, clockwise (seen from above); propeller disc radius 0.127 m (10 inch). -->
  <link name="rotor_1">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.127" length="0.005"/></geometry>
      <material name="quad_prop"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.127" length="0.005"/></geometry>
    </collision>
  </link>
  <joint name="rotor_1_joint" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_1"/>
    <origin xyz="-0.15909902576697318 0.15909902576697318 0.03" rpy="0 0 0"/>
  </joint>
  <!-- rotor_2: rear-right, counter-clockwise (seen from above); propeller disc radius 0.127 m (10 inch). -->
  <link name="rotor_2">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.127" length="0.005"/></geometry>
      <material name="quad_prop"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.127" length="0.005"/></geometry>
    </collision>
  </link>
  <joint name="rotor_2_joint" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_2"/>
    <origin xyz="-0.15909902576697318 -0.15909902576697318 0.03" rpy="0 0 0"/>
  </joint>
  <!-- rotor_3: front-right, clockwise (seen from above); propeller disc radius 0.127 m (10 inch). -->
  <link name="rotor_3">
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.127" length="0.005"/></geometry>
      <material name="quad_prop"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.127" length="0.005"/></geometry>
    </collision>
  </link>
  <joint name="rotor_3_joint" type="fixed">
    <parent link="base_link"/>
    <child link="rotor_3"/>
    <origin xyz="0.15909902576697318 -0.15909902576697318 0.03" rpy="0 0 0"/>
  </joint>
  <!-- Forward camera (x along the optical axis) and its optical frame. -->
  <link name="camera"/>
  <joint name="camera_joint" type="fixed">
    <parent link="base_link"/>
    <child link="camera"/>
    <origin xyz="0.07 0 0" rpy="0 0 0"/>
  </joint>
  <link name="camera_optical"/>
  <joint name="camera_optical_joint" type="fixed">
    <parent link="camera"/>
    <child link="camera_optical"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 -1.5707963267948966"/>
  </joint>
  <!-- Forward laser range finder (x along the central beam; the 16-beam row fans about z). -->
  <link name="laser"/>
  <joint name="laser_joint" type="fixed">
    <parent link="base_link"/>
    <child link="laser"/>
    <origin xyz="0.07 0 -0.02" rpy="0 0 0"/>
  </joint>
</robot>
