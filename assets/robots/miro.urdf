<?xml version="1.0"?>
<!--
  MiRo (Consequential Robotics) kinematic model, written for this project from published numbers
  (wheel radius 0.045 m, track 0.164 m, body tilt -5 deg, neck LIFT 8..60 deg, YAW -55..55 deg,
  PITCH -22..8 deg, eye cameras at (0.0377, +-0.0431, 0.0568) m in the head, turned 27 deg outward).
  No vendor file was used. Every other number is a choice documented in assets/robots/README.md.
  Frames: every link frame is x forward, y left, z up (ROS REP 103) except the *_optical links
  (z along the optical axis, x right, y down: the OpenCV/ROS optical convention).
-->
<robot name="miro">
  <material name="miro_white"><color rgba="0.92 0.92 0.90 1"/></material>
  <material name="miro_grey"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="miro_black"><color rgba="0.05 0.05 0.05 1"/></material>

  <!-- Root: on the floor, midway between the two wheel contact points. -->
  <link name="base_link"/>

  <link name="body">
    <inertial>
      <origin xyz="-0.03 0 0.035" rpy="0 0 0"/>
      <mass value="2.4"/>
      <inertia ixx="0.00538" ixy="0" ixz="0" iyy="0.01552" iyz="0" izz="0.0169"/>
    </inertial>
    <visual>
      <origin xyz="-0.03 0 0.035" rpy="0 0 0"/>
      <geometry><box size="0.26 0.13 0.10"/></geometry>
      <material name="miro_white"/>
    </visual>
    <collision>
      <origin xyz="-0.03 0 0.035" rpy="0 0 0"/>
      <geometry><box size="0.26 0.13 0.10"/></geometry>
    </collision>
  </link>
  <!-- Body origin on the wheel axle; fixed pitch -5 deg about +y (front raised by 5 deg). -->
  <joint name="body_joint" type="fixed">
    <parent link="base_link"/>
    <child link="body"/>
    <origin xyz="0 0 0.045" rpy="0 -0.08726646259971647 0"/>
  </joint>

  <link name="wheel_left">
    <inertial>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <mass value="0.12"/>
      <inertia ixx="6.475e-05" ixy="0" ixz="0" iyy="6.475e-05" iyz="0" izz="0.0001215"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.02"/></geometry>
      <material name="miro_black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.02"/></geometry>
    </collision>
  </link>
  <joint name="wheel_left_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_left"/>
    <origin xyz="0 0.082 0.045" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="1.0" velocity="20.0"/>
  </joint>

  <link name="wheel_right">
    <inertial>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <mass value="0.12"/>
      <inertia ixx="6.475e-05" ixy="0" ixz="0" iyy="6.475e-05" iyz="0" izz="0.0001215"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.02"/></geometry>
      <material name="miro_black"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.045" length="0.02"/></geometry>
    </collision>
  </link>
  <joint name="wheel_right_joint" type="continuous">
    <parent link="base_link"/>
    <child link="wheel_right"/>
    <origin xyz="0 -0.082 0.045" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit effort="1.0" velocity="20.0"/>
  </joint>

  <!-- Rear caster: a ball touching the floor behind the wheels. -->
  <link name="caster">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="1.8e-06" ixy="0" ixz="0" iyy="1.8e-06" iyz="0" izz="1.8e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.015"/></geometry>
      <material name="miro_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.015"/></geometry>
    </collision>
  </link>
  <joint name="caster_joint" type="fixed">
    <parent link="base_link"/>
    <child link="caster"/>
    <origin xyz="-0.11 0 0.015" rpy="0 0 0"/>
  </joint>

  <!-- Neck: LIFT about +y at the front top of the body; 0 = neck along body +z, positive leans forward. -->
  <link name="neck">
    <inertial>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <mass value="0.15"/>
      <inertia ixx="7.625e-05" ixy="0" ixz="0" iyy="7.625e-05" iyz="0" izz="3e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.07"/></geometry>
      <material name="miro_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.035" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.07"/></geometry>
    </collision>
  </link>
  <joint name="lift" type="revolute">
    <parent link="body"/>
    <child link="neck"/>
    <origin xyz="0.075 0 0.085" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.13962634015954636" upper="1.0471975511965976" effort="2.0" velocity="1.5"/>
  </joint>

  <!-- YAW about the neck axis at the top of the neck. -->
  <link name="neck_yaw">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.02"/>
      <inertia ixx="2e-06" ixy="0" ixz="0" iyy="2e-06" iyz="0" izz="2e-06"/>
    </inertial>
  </link>
  <joint name="yaw" type="revolute">
    <parent link="neck"/>
    <child link="neck_yaw"/>
    <origin xyz="0 0 0.07" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.9599310885968813" upper="0.9599310885968813" effort="1.0" velocity="2.0"/>
  </joint>

  <!-- PITCH about +y (positive looks down). The -34 deg in the origin makes the head level
       (relative to the body) at LIFT = 34 deg, the middle of the LIFT range, and PITCH = 0. -->
  <link name="head">
    <inertial>
      <origin xyz="-0.01 0 0.035" rpy="0 0 0"/>
      <mass value="0.35"/>
      <inertia ixx="0.000423" ixy="0" ixz="0" iyy="0.000373" iyz="0" izz="0.000423"/>
    </inertial>
    <visual>
      <origin xyz="-0.01 0 0.035" rpy="0 0 0"/>
      <geometry><box size="0.08 0.09 0.08"/></geometry>
      <material name="miro_white"/>
    </visual>
    <collision>
      <origin xyz="-0.01 0 0.035" rpy="0 0 0"/>
      <geometry><box size="0.08 0.09 0.08"/></geometry>
    </collision>
  </link>
  <joint name="pitch" type="revolute">
    <parent link="neck_yaw"/>
    <child link="head"/>
    <origin xyz="0 0 0" rpy="0 -0.5934119456780721 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.3839724354387525" upper="0.13962634015954636" effort="1.0" velocity="2.0"/>
  </joint>

  <!-- Eye cameras: x along the optical axis, y left, z up; turned 27 deg outward about head +z. -->
  <link name="camera_left"/>
  <joint name="camera_left_joint" type="fixed">
    <parent link="head"/>
    <child link="camera_left"/>
    <origin xyz="0.0377 0.0431 0.0568" rpy="0 0 0.47123889803846897"/>
  </joint>
  <link name="camera_right"/>
  <joint name="camera_right_joint" type="fixed">
    <parent link="head"/>
    <child link="camera_right"/>
    <origin xyz="0.0377 -0.0431 0.0568" rpy="0 0 -0.47123889803846897"/>
  </joint>

  <!-- Optical frames (z along the optical axis, x right, y down) for the renderer and stereo code. -->
  <link name="camera_left_optical"/>
  <joint name="camera_left_optical_joint" type="fixed">
    <parent link="camera_left"/>
    <child link="camera_left_optical"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 -1.5707963267948966"/>
  </joint>
  <link name="camera_right_optical"/>
  <joint name="camera_right_optical_joint" type="fixed">
    <parent link="camera_right"/>
    <child link="camera_right_optical"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 -1.5707963267948966"/>
  </joint>

  <!-- Sonar in the nose, below the eyes on the front face of the head; x along the beam. -->
  <link name="sonar"/>
  <joint name="sonar_joint" type="fixed">
    <parent link="head"/>
    <child link="sonar"/>
    <origin xyz="0.03 0 0.015" rpy="0 0 0"/>
  </joint>
</robot>
