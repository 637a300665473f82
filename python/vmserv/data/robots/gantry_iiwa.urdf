<?xml version="1.0"?>
<!--
  vmserv gantry arm: a KUKA LBR iiwa 14 R820 hung upside down from the carriage of an XY gantry
  (two prismatic joints), with an eye-in-hand camera, for a scene on the plane z = 0.

  Chain: world -> gantry_x (prismatic, x) -> gantry_y (prismatic, y) -> fixed mount (the arm
  base 1.95 m above the plane, rotated pi about x so that the arm hangs down) -> the iiwa's
  seven revolute joints (kinematic origins and axes as pybullet_data's kuka_iiwa/model.urdf;
  position and velocity limits from the iiwa 14 R820 data sheet) -> fixed camera_joint (the
  hand-eye transform eMc) -> camera_optical (z = optical axis, x right, y down in the image).

  Meshes are pybullet_data's, referenced as kuka_iiwa/meshes/...: the loader places this file
  beside a link to that directory. Every inertial frame coincides with its link frame, so that
  pybullet's link (centre-of-mass) frames are the URDF frames. Collision shapes are omitted:
  the arm is integrated kinematically.
  Limits are enforced by vmserv (pybullet does not enforce URDF limits).
-->
<robot name="vmserv_gantry_iiwa">
  <material name="gantry_grey"><color rgba="0.55 0.57 0.6 1"/></material>
  <material name="iiwa_grey"><color rgba="0.82 0.82 0.82 1"/></material>
  <material name="iiwa_orange"><color rgba="1.0 0.42 0.04 1"/></material>
  <material name="camera_black"><color rgba="0.1 0.1 0.12 1"/></material>

  <link name="world">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
  </link>

  <joint name="gantry_x" type="prismatic">
    <parent link="world"/>
    <child link="gantry_bridge"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-1.5" upper="1.5" velocity="0.5" effort="1000"/>
  </joint>
  <link name="gantry_bridge">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="20.0"/>
      <inertia ixx="1.0" ixy="0" ixz="0" iyy="1.0" iyz="0" izz="1.0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 2.12" rpy="0 0 0"/>
      <geometry><box size="0.12 2.9 0.1"/></geometry>
      <material name="gantry_grey"/>
    </visual>
  </link>

  <joint name="gantry_y" type="prismatic">
    <parent link="gantry_bridge"/>
    <child link="gantry_carriage"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.2" upper="1.2" velocity="0.5" effort="1000"/>
  </joint>
  <link name="gantry_carriage">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="8.0"/>
      <inertia ixx="0.2" ixy="0" ixz="0" iyy="0.2" iyz="0" izz="0.2"/>
    </inertial>
    <visual>
      <origin xyz="0 0 2.0" rpy="0 0 0"/>
      <geometry><box size="0.3 0.3 0.1"/></geometry>
      <material name="gantry_grey"/>
    </visual>
  </link>

  <joint name="arm_mount" type="fixed">
    <parent link="gantry_carriage"/>
    <child link="lbr_iiwa_link_0"/>
    <origin xyz="0 0 1.95" rpy="3.14159265358979 0 0"/>
  </joint>
  <link name="lbr_iiwa_link_0">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="kuka_iiwa/meshes/link_0.obj"/></geometry>
      <material name="iiwa_grey"/>
    </visual>
  </link>

  <joint name="lbr_iiwa_joint_1" type="revolute">
    <parent link="lbr_iiwa_link_0"/>
    <child link="lbr_iiwa_link_1"/>
    <origin xyz="0 0 0.1575" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597284" upper="2.9670597284" velocity="1.483530" effort="300"/>
  </joint>
  <link name="lbr_iiwa_link_1">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="kuka_iiwa/meshes/link_1.obj"/></geometry>
      <material name="iiwa_grey"/>
    </visual>
  </link>

  <joint name="lbr_iiwa_joint_2" type="revolute">
    <parent link="lbr_iiwa_link_1"/>
    <child link="lbr_iiwa_link_2"/>
    <origin xyz="0 0 0.2025" rpy="1.5707963267949 0 3.14159265358979"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951024" upper="2.0943951024" velocity="1.483530" effort="300"/>
  </joint>
  <link name="lbr_iiwa_link_2">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="kuka_iiwa/meshes/link_2.obj"/></geometry>
      <material name="iiwa_orange"/>
    </visual>
  </link>

  <joint name="lbr_iiwa_joint_3" type="revolute">
    <parent link="lbr_iiwa_link_2"/>
    <child link="lbr_iiwa_link_3"/>
    <origin xyz="0 0.2045 0" rpy="1.5707963267949 0 3.14159265358979"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597284" upper="2.9670597284" velocity="1.745329" effort="300"/>
  </joint>
  <link name="lbr_iiwa_link_3">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="3.0"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="kuka_iiwa/meshes/link_3.obj"/></geometry>
      <material name="iiwa_grey"/>
    </visual>
  </link>

  <joint name="lbr_iiwa_joint_4" type="revolute">
    <parent link="lbr_iiwa_link_3"/>
    <child link="lbr_iiwa_link_4"/>
    <origin xyz="0 0 0.2155" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951024" upper="2.0943951024" velocity="1.308997" effort="300"/>
  </joint>
  <link name="lbr_iiwa_link_4">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.7"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="kuka_iiwa/meshes/link_4.obj"/></geometry>
      <material name="iiwa_orange"/>
    </visual>
  </link>

  <joint name="lbr_iiwa_joint_5" type="revolute">
    <parent link="lbr_iiwa_link_4"/>
    <child link="lbr_iiwa_link_5"/>
    <origin xyz="0 0.1845 0" rpy="-1.5707963267949 3.14159265358979 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597284" upper="2.9670597284" velocity="2.268928" effort="300"/>
  </joint>
  <link name="lbr_iiwa_link_5">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.7"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="kuka_iiwa/meshes/link_5.obj"/></geometry>
      <material name="iiwa_grey"/>
    </visual>
  </link>

  <joint name="lbr_iiwa_joint_6" type="revolute">
    <parent link="lbr_iiwa_link_5"/>
    <child link="lbr_iiwa_link_6"/>
    <origin xyz="0 0 0.2155" rpy="1.5707963267949 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0943951024" upper="2.0943951024" velocity="2.356194" effort="300"/>
  </joint>
  <link name="lbr_iiwa_link_6">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="kuka_iiwa/meshes/link_6.obj"/></geometry>
      <material name="iiwa_orange"/>
    </visual>
  </link>

  <joint name="lbr_iiwa_joint_7" type="revolute">
    <parent link="lbr_iiwa_link_6"/>
    <child link="lbr_iiwa_link_7"/>
    <origin xyz="0 0.081 0" rpy="-1.5707963267949 3.14159265358979 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0543261910" upper="3.0543261910" velocity="2.356194" effort="300"/>
  </joint>
  <link name="lbr_iiwa_link_7">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.005"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="kuka_iiwa/meshes/link_7.obj"/></geometry>
      <material name="iiwa_grey"/>
    </visual>
  </link>

  <!-- The hand-eye transform eMc (e = lbr_iiwa_link_7, c = camera_optical): the camera sits
       0.09 m beyond joint 7 and 0.05 m off its axis, its optical axis along link 7's z. -->
  <joint name="camera_joint" type="fixed">
    <parent link="lbr_iiwa_link_7"/>
    <child link="camera_optical"/>
    <origin xyz="0.05 0 0.09" rpy="0 0 0"/>
  </joint>
  <link name="camera_optical">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="0.0005" ixy="0" ixz="0" iyy="0.0005" iyz="0" izz="0.0005"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <geometry><box size="0.06 0.04 0.04"/></geometry>
      <material name="camera_black"/>
    </visual>
  </link>
</robot>
