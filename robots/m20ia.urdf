<?xml version="1.0"?>
<!--
  FANUC M-20iA (20 kg payload, 1811 mm reach): robot description.

  Kinematics and limits after the ROS-Industrial fanuc support packages, which take them from
  FANUC's mechanical-unit manuals. Lengths in m, angles in rad, velocity in rad/s, effort in N m.

  joint_3 is the URDF J3: j3_urdf = J3_fanuc + J2_fanuc (FANUC measures J3 from the horizontal).
  At the zero pose every link frame is parallel to base_link, the upper arm points up (+Z) and the
  forearm and wrist point forward (+X). The fixed frame "base" is FANUC World, at the J2 axis height.

  Geometry: boxes and cylinders only, an envelope of the real arm. Collision is identical to visual
  and is meant for line-of-sight occlusion of the tracker; no link reaches in front of the flange
  face at the zero pose. Masses are approximate (arm about 250 kg); each link's inertia is
  computed from its primitives as one solid of uniform density. Effort is an order of magnitude,
  not a rated value.
-->
<robot name="fanuc_m20ia">

  <material name="fanuc_yellow"><color rgba="0.96 0.76 0.05 1"/></material>
  <material name="fanuc_dark_grey"><color rgba="0.2 0.2 0.2 1"/></material>
  <material name="flange_steel"><color rgba="0.6 0.6 0.62 1"/></material>

  <!-- Fixed base on the floor, dark grey: cylinder r 230 mm, 180 mm high. -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.09" rpy="0 0 0"/>
      <mass value="70"/>
      <inertia ixx="1.115" ixy="0" ixz="0" iyy="1.115" iyz="0" izz="1.852"/>
    </inertial>
    <visual name="plinth">
      <origin xyz="0 0 0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.23" length="0.18"/></geometry>
      <material name="fanuc_dark_grey"/>
    </visual>
    <collision name="plinth">
      <origin xyz="0 0 0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.23" length="0.18"/></geometry>
    </collision>
  </link>

  <!-- J1 turret: vertical cylinder, shoulder block up to the J2 axis, J2 motor on the -Y side. -->
  <link name="link_1">
    <inertial>
      <origin xyz="0.0281 -0.016 -0.1625" rpy="0 0 0"/>
      <mass value="60"/>
      <inertia ixx="1.42" ixy="0.1168" ixz="-0.2181" iyy="1.378" iyz="0.1557" izz="1.45"/>
    </inertial>
    <visual name="turret">
      <origin xyz="0 0 -0.225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.2" length="0.24"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <visual name="shoulder">
      <origin xyz="0.065 0 -0.0525" rpy="0 0 0"/>
      <geometry><box size="0.37 0.32 0.105"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <visual name="j2_motor">
      <origin xyz="0.15 -0.23 0" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.085" length="0.14"/></geometry>
      <material name="fanuc_dark_grey"/>
    </visual>
    <collision name="turret">
      <origin xyz="0 0 -0.225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.2" length="0.24"/></geometry>
    </collision>
    <collision name="shoulder">
      <origin xyz="0.065 0 -0.0525" rpy="0 0 0"/>
      <geometry><box size="0.37 0.32 0.105"/></geometry>
    </collision>
    <collision name="j2_motor">
      <origin xyz="0.15 -0.23 0" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.085" length="0.14"/></geometry>
    </collision>
  </link>

  <!-- Upper arm (J2 arm): vertical box from the J2 axis to the J3 axis, round hubs at both ends. -->
  <link name="link_2">
    <inertial>
      <origin xyz="0 0 0.3369" rpy="0 0 0"/>
      <mass value="50"/>
      <inertia ixx="5.5" ixy="0" ixz="0" iyy="5.418" iyz="0" izz="0.465"/>
    </inertial>
    <visual name="j2_hub">
      <origin xyz="0 0 0" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.15" length="0.3"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <visual name="upper_arm">
      <origin xyz="0 0 0.395" rpy="0 0 0"/>
      <geometry><box size="0.18 0.22 0.79"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <visual name="j3_hub">
      <origin xyz="0 0 0.79" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.12" length="0.26"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <collision name="j2_hub">
      <origin xyz="0 0 0" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.15" length="0.3"/></geometry>
    </collision>
    <collision name="upper_arm">
      <origin xyz="0 0 0.395" rpy="0 0 0"/>
      <geometry><box size="0.18 0.22 0.79"/></geometry>
    </collision>
    <collision name="j3_hub">
      <origin xyz="0 0 0.79" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.12" length="0.26"/></geometry>
    </collision>
  </link>

  <!-- J3 casing: box around the J3 axis holding the forearm root, J4 motor at the back. -->
  <link name="link_3">
    <inertial>
      <origin xyz="-0.0228 0 0.1367" rpy="0 0 0"/>
      <mass value="35"/>
      <inertia ixx="0.7507" ixy="0" ixz="0.05072" iyy="0.9446" iyz="0" izz="0.571"/>
    </inertial>
    <visual name="j3_casing">
      <origin xyz="-0.01 0 0.13" rpy="0 0 0"/>
      <geometry><box size="0.32 0.26 0.44"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <visual name="j4_motor">
      <origin xyz="-0.24 0 0.25" rpy="0 1.5707963268 0"/>
      <geometry><cylinder radius="0.07" length="0.14"/></geometry>
      <material name="fanuc_dark_grey"/>
    </visual>
    <collision name="j3_casing">
      <origin xyz="-0.01 0 0.13" rpy="0 0 0"/>
      <geometry><box size="0.32 0.26 0.44"/></geometry>
    </collision>
    <collision name="j4_motor">
      <origin xyz="-0.24 0 0.25" rpy="0 1.5707963268 0"/>
      <geometry><cylinder radius="0.07" length="0.14"/></geometry>
    </collision>
  </link>

  <!-- Forearm: cylinder along the J4 axis ending in a fork that holds the J5 axis. -->
  <link name="link_4">
    <inertial>
      <origin xyz="0.4701 0 0" rpy="0 0 0"/>
      <mass value="22"/>
      <inertia ixx="0.1032" ixy="0" ixz="0" iyy="0.9777" iyz="0" izz="0.9926"/>
    </inertial>
    <visual name="forearm">
      <origin xyz="0.43 0 0" rpy="0 1.5707963268 0"/>
      <geometry><cylinder radius="0.09" length="0.62"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <visual name="fork_left">
      <origin xyz="0.805 0.09 0" rpy="0 0 0"/>
      <geometry><box size="0.21 0.03 0.15"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <visual name="fork_right">
      <origin xyz="0.805 -0.09 0" rpy="0 0 0"/>
      <geometry><box size="0.21 0.03 0.15"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <collision name="forearm">
      <origin xyz="0.43 0 0" rpy="0 1.5707963268 0"/>
      <geometry><cylinder radius="0.09" length="0.62"/></geometry>
    </collision>
    <collision name="fork_left">
      <origin xyz="0.805 0.09 0" rpy="0 0 0"/>
      <geometry><box size="0.21 0.03 0.15"/></geometry>
    </collision>
    <collision name="fork_right">
      <origin xyz="0.805 -0.09 0" rpy="0 0 0"/>
      <geometry><box size="0.21 0.03 0.15"/></geometry>
    </collision>
  </link>

  <!-- Wrist: J5 hub between the fork prongs and a short nose along the J6 axis. -->
  <link name="link_5">
    <inertial>
      <origin xyz="0.0126 0 0" rpy="0 0 0"/>
      <mass value="11.5"/>
      <inertia ixx="0.03207" ixy="0" ixz="0" iyy="0.02903" iyz="0" izz="0.03415"/>
    </inertial>
    <visual name="j5_hub">
      <origin xyz="0 0 0" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.07" length="0.15"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <visual name="wrist">
      <origin xyz="0.04 0 0" rpy="0 1.5707963268 0"/>
      <geometry><cylinder radius="0.065" length="0.08"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <collision name="j5_hub">
      <origin xyz="0 0 0" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.07" length="0.15"/></geometry>
    </collision>
    <collision name="wrist">
      <origin xyz="0.04 0 0" rpy="0 1.5707963268 0"/>
      <geometry><cylinder radius="0.065" length="0.08"/></geometry>
    </collision>
  </link>

  <!-- Flange disc, face in the plane x = 0 of this frame. -->
  <link name="link_6">
    <inertial>
      <origin xyz="-0.01 0 0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.00293" ixy="0" ixz="0" iyy="0.001515" iyz="0" izz="0.001515"/>
    </inertial>
    <visual name="flange_disc">
      <origin xyz="-0.01 0 0" rpy="0 1.5707963268 0"/>
      <geometry><cylinder radius="0.0625" length="0.02"/></geometry>
      <material name="flange_steel"/>
    </visual>
    <collision name="flange_disc">
      <origin xyz="-0.01 0 0" rpy="0 1.5707963268 0"/>
      <geometry><cylinder radius="0.0625" length="0.02"/></geometry>
    </collision>
  </link>

  <!-- Frames without mass: FANUC World (at the J2 axis height), faceplate and tool0. -->
  <link name="base"/>
  <link name="flange"/>
  <link name="tool0"/>

  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0.525" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <!-- -170 / +170 deg, 195 deg/s -->
    <limit lower="-2.967059728" upper="2.967059728" velocity="3.403392041" effort="3000"/>
  </joint>

  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.150 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <!-- -100 / +160 deg, 175 deg/s -->
    <limit lower="-1.745329252" upper="2.792526803" velocity="3.054326191" effort="3000"/>
  </joint>

  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 0 0.790" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <!-- -185 / +273.12 deg, 180 deg/s -->
    <limit lower="-3.228859116" upper="4.766843253" velocity="3.141592654" effort="1500"/>
  </joint>

  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0 0 0.250" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <!-- -200 / +200 deg, 360 deg/s -->
    <limit lower="-3.490658504" upper="3.490658504" velocity="6.283185307" effort="50"/>
  </joint>

  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0.835 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <!-- -140 / +140 deg, 360 deg/s -->
    <limit lower="-2.443460953" upper="2.443460953" velocity="6.283185307" effort="50"/>
  </joint>

  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0.100 0 0" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <!-- -270 / +270 deg, 550 deg/s -->
    <limit lower="-4.712388980" upper="4.712388980" velocity="9.599310886" effort="25"/>
  </joint>

  <!-- FANUC World: base_link raised to the height of the J2 axis. -->
  <joint name="base_link-base" type="fixed">
    <parent link="base_link"/>
    <child link="base"/>
    <origin xyz="0 0 0.525" rpy="0 0 0"/>
  </joint>

  <!-- Faceplate: +X out of the flange at the zero pose, as joint_6. -->
  <joint name="joint_6-flange" type="fixed">
    <parent link="link_6"/>
    <child link="flange"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>

  <!-- tool0 (FANUC UT0): +Z out of the flange. -->
  <joint name="flange-tool0" type="fixed">
    <parent link="flange"/>
    <child link="tool0"/>
    <origin xyz="0 0 0" rpy="3.14159265359 -1.57079632679 0"/>
  </joint>

</robot>
