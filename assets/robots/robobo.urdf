<?xml version="1.0"?>
<!--
  Robobo (MINT/Universidade da Coruna) educational robot: differential-drive base with five front
  infrared sensors and a smartphone camera on a pan-tilt unit, written for this project (no vendor
  file used). Every number is documented in assets/robots/README.md.
  Frames: x forward, y left, z up; IR links have x along the beam; camera_optical is z forward,
  x right, y down.
-->
<robot name="robobo">
  <material name="robobo_white"><color rgba="0.95 0.95 0.95 1"/></material>
  <material name="robobo_black"><color rgba="0.05 0.05 0.05 1"/></material>
  <material name="robobo_phone"><color rgba="0.1 0.1 0.12 1"/></material>
  <!-- Root: on the floor, midway between the wheel contact points. -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <mass value="0.9"/>
      <inertia ixx="0.0014" ixy="0" ixz="0" iyy="0.0022" iyz="0" izz="0.0030"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><box size="0.18 0.14 0.07"/></geometry>
      <material name="robobo_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><box size="0.18 0.14 0.07"/></geometry>
    </collision>
  </link>
  <link name="wheel_left">
    <inertial>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1.4e-05" ixy="0" ixz="0" iyy="1.4e-05" iyz="0" izz="2.6e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.032" length="0.015"/></geometry>
      <material name="robobo_black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.032" length="0.015"/></geometry>
    </collision>
  </link>
  <joint name="wheel_left_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_left"/>
    <origin xyz="0 0.0575 0.032" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="0.5" velocity="15.0"/>
  </joint>
  <link name="wheel_right">
    <inertial>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1.4e-05" ixy="0" ixz="0" iyy="1.4e-05" iyz="0" izz="2.6e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.032" length="0.015"/></geometry>
      <material name="robobo_black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.032" length="0.015"/></geometry>
    </collision>
  </link>
  <joint name="wheel_right_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_right"/>
    <origin xyz="0 -0.0575 0.032" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="0.5" velocity="15.0"/>
  </joint>
  <link name="ir_front_ll"/>
  <joint name="ir_front_ll_joint" type="fixed">
    <parent link="base_link"/>
    <child link="ir_front_ll"/>
    <origin xyz="0.092 0.055 0.03" rpy="0 0 0.7853981633974483"/>
  </joint>
  <link name="ir_front_l"/>
  <joint name="ir_front_l_joint" type="fixed">
    <parent link="base_link"/>
    <child link="ir_front_l"/>
    <origin xyz="0.092 0.03 0.03" rpy="0 0 0.2617993877991494"/>
  </joint>
  <link name="ir_front_c"/>
  <joint name="ir_front_c_joint" type="fixed">
    <parent link="base_link"/>
    <child link="ir_front_c"/>
    <origin xyz="0.092 0.0 0.03" rpy="0 0 0.0"/>
  </joint>
  <link name="ir_front_r"/>
  <joint name="ir_front_r_joint" type="fixed">
    <parent link="base_link"/>
    <child link="ir_front_r"/>
    <origin xyz="0.092 -0.03 0.03" rpy="0 0 -0.2617993877991494"/>
  </joint>
  <link name="ir_front_rr"/>
  <joint name="ir_front_rr_joint" type="fixed">
    <parent link="base_link"/>
    <child link="ir_front_rr"/>
    <origin xyz="0.092 -0.055 0.03" rpy="0 0 -0.7853981633974483"/>
  </joint>
  <!-- Pan about +z (positive turns left), on top of the base behind its centre. -->
  <link name="pan_link">
    <inertial>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="1e-05" ixy="0" ixz="0" iyy="1e-05" iyz="0" izz="1e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.01" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.02"/></geometry>
      <material name="robobo_white"/>
    </visual>
  </link>
  <joint name="pan" type="revolute">
    <parent link="base_link"/>
    <child link="pan_link"/>
    <origin xyz="-0.02 0 0.08" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="0.5" velocity="2.0"/>
  </joint>
  <!-- Tilt: 90 deg holds the phone upright (camera axis horizontal); below 90 deg the camera looks
       down by (90 deg - tilt). Axis -y with a +90 deg pitch in the origin gives exactly that. -->
  <link name="phone">
    <inertial>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <mass value="0.17"/>
      <inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.0003" iyz="0" izz="0.00002"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.07" rpy="0 0 0"/>
      <geometry><box size="0.009 0.075 0.15"/></geometry>
      <material name="robobo_phone"/>
    </visual>
  </link>
  <joint name="tilt" type="revolute">
    <parent link="pan_link"/>
    <child link="phone"/>
    <origin xyz="0 0 0.03" rpy="0 1.5707963267948966 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0.08726646259971647" upper="1.8325957145940461" effort="0.5" velocity="2.0"/>
  </joint>
  <link name="camera"/>
  <joint name="camera_joint" type="fixed">
    <parent link="phone"/>
    <child link="camera"/>
    <origin xyz="0.0045 0 0.13" rpy="0 0 0"/>
  </joint>
  <link name="camera_optical"/>
  <joint name="camera_optical_joint" type="fixed">
    <parent link="camera"/>
    <child link="camera_optical"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 -1.5707963267948966"/>
  </joint>
</robot>
