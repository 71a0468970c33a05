<?xml version="1.0"?>
<!--
  FANUC LR Mate 200iC (5 kg payload, 704 mm reach): robot description.

  Kinematics and limits after the ROS-Industrial fanuc support packages, which take them from
  FANUC's mechanical-unit manuals. Lengths in m, angles in rad, velocity in rad/s, effort in N m.

  joint_3 is the URDF J3: j3_urdf = J3_fanuc + J2_fanuc (FANUC measures J3 from the horizontal).
  At the zero pose every link frame is parallel to base_link, the upper arm points up (+Z) and the
  forearm and wrist point forward (+X). The fixed frame "base" is FANUC World, at the J2 axis height.

  Geometry: boxes and cylinders only, an envelope of the real arm. Collision is identical to visual
  and is meant for line-of-sight occlusion of the tracker; no link reaches in front of the flange
  face at the zero pose. Masses are approximate (arm about 27 kg); each link's inertia is
  computed from its primitives as one solid of uniform density. Effort is an order of magnitude,
  not a rated value.
-->
<robot name="fanuc_lrmate200ic">

  <material name="fanuc_yellow"><color rgba="0.96 0.76 0.05 1"/></material>
  <material name="fanuc_dark_grey"><color rgba="0.2 0.2 0.2 1"/></material>
  <material name="flange_steel"><color rgba="0.6 0.6 0.62 1"/></material>

  <!-- Fixed base on the floor, dark grey: cylinder r 95 mm, 100 mm high. -->
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="8"/>
      <inertia ixx="0.02472" ixy="0" ixz="0" iyy="0.02472" iyz="0" izz="0.0361"/>
    </inertial>
    <visual name="plinth">
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.095" length="0.1"/></geometry>
      <material name="fanuc_dark_grey"/>
    </visual>
    <collision name="plinth">
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.095" length="0.1"/></geometry>
    </collision>
  </link>

  <!-- J1 turret: vertical cylinder, shoulder block up to the J2 axis, J2 motor on the -Y side. -->
  <link name="link_1">
    <inertial>
      <origin xyz="0.0134 -0.0072 -0.1033" rpy="0 0 0"/>
      <mass value="6"/>
      <inertia ixx="0.04291" ixy="0.002673" ixz="-0.006507" iyy="0.04249" iyz="0.004484" izz="0.02583"/>
    </inertial>
    <visual name="turret">
      <origin xyz="0 0 -0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.16"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <visual name="shoulder">
      <origin xyz="0.025 0 -0.0375" rpy="0 0 0"/>
      <geometry><box size="0.16 0.14 0.075"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <visual name="j2_motor">
      <origin xyz="0.075 -0.1 0" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.045" length="0.06"/></geometry>
      <material name="fanuc_dark_grey"/>
    </visual>
    <collision name="turret">
      <origin xyz="0 0 -0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.16"/></geometry>
    </collision>
    <collision name="shoulder">
      <origin xyz="0.025 0 -0.0375" rpy="0 0 0"/>
      <geometry><box size="0.16 0.14 0.075"/></geometry>
    </collision>
    <collision name="j2_motor">
      <origin xyz="0.075 -0.1 0" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.045" length="0.06"/></geometry>
    </collision>
  </link>

  <!-- Upper arm (J2 arm): vertical box from the J2 axis to the J3 axis, round hubs at both ends. -->
  <link name="link_2">
    <inertial>
      <origin xyz="0 0 0.1316" rpy="0 0 0"/>
      <mass value="5"/>
      <inertia ixx="0.07969" ixy="0" ixz="0" iyy="0.07766" iyz="0" izz="0.00938"/>
    </inertial>
    <visual name="j2_hub">
      <origin xyz="0 0 0" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.06" length="0.14"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <visual name="upper_arm">
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><box size="0.09 0.1 0.3"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <visual name="j3_hub">
      <origin xyz="0 0 0.3" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.05" length="0.12"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <collision name="j2_hub">
      <origin xyz="0 0 0" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.06" length="0.14"/></geometry>
    </collision>
    <collision name="upper_arm">
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><box size="0.09 0.1 0.3"/></geometry>
    </collision>
    <collision name="j3_hub">
      <origin xyz="0 0 0.3" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.05" length="0.12"/></geometry>
    </collision>
  </link>

  <!-- J3 casing: box around the J3 axis holding the forearm root, J4 motor at the back. -->
  <link name="link_3">
    <inertial>
      <origin xyz="-0.0121 0 0.0504" rpy="0 0 0"/>
      <mass value="3.6"/>
      <inertia ixx="0.009388" ixy="0" ixz="0.0008518" iyy="0.0132" iyz="0" izz="0.01055"/>
    </inertial>
    <visual name="j3_casing">
      <origin xyz="-0.0025 0 0.0475" rpy="0 0 0"/>
      <geometry><box size="0.125 0.11 0.145"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <visual name="j4_motor">
      <origin xyz="-0.095 0 0.075" rpy="0 1.5707963268 0"/>
      <geometry><cylinder radius="0.035" length="0.06"/></geometry>
      <material name="fanuc_dark_grey"/>
    </visual>
    <collision name="j3_casing">
      <origin xyz="-0.0025 0 0.0475" rpy="0 0 0"/>
      <geometry><box size="0.125 0.11 0.145"/></geometry>
    </collision>
    <collision name="j4_motor">
      <origin xyz="-0.095 0 0.075" rpy="0 1.5707963268 0"/>
      <geometry><cylinder radius="0.035" length="0.06"/></geometry>
    </collision>
  </link>

  <!-- Forearm: cylinder along the J4 axis ending in a fork that holds the J5 axis. -->
  <link name="link_4">
    <inertial>
      <origin xyz="0.177 0 0" rpy="0 0 0"/>
      <mass value="2.8"/>
      <inertia ixx="0.002638" ixy="0" ixz="0" iyy="0.01712" iyz="0" izz="0.01736"/>
    </inertial>
    <visual name="forearm">
      <origin xyz="0.165 0 0" rpy="0 1.5707963268 0"/>
      <geometry><cylinder radius="0.042" length="0.23"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <visual name="fork_left">
      <origin xyz="0.31 0.036 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.012 0.06"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <visual name="fork_right">
      <origin xyz="0.31 -0.036 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.012 0.06"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <collision name="forearm">
      <origin xyz="0.165 0 0" rpy="0 1.5707963268 0"/>
      <geometry><cylinder radius="0.042" length="0.23"/></geometry>
    </collision>
    <collision name="fork_left">
      <origin xyz="0.31 0.036 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.012 0.06"/></geometry>
    </collision>
    <collision name="fork_right">
      <origin xyz="0.31 -0.036 0" rpy="0 0 0"/>
      <geometry><box size="0.08 0.012 0.06"/></geometry>
    </collision>
  </link>

  <!-- Wrist: J5 hub between the fork prongs and a short nose along the J6 axis. -->
  <link name="link_5">
    <inertial>
      <origin xyz="0.0176 0 0" rpy="0 0 0"/>
      <mass value="1.45"/>
      <inertia ixx="0.000664" ixy="0" ixz="0" iyy="0.001209" iyz="0" izz="0.001263"/>
    </inertial>
    <visual name="j5_hub">
      <origin xyz="0 0 0" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.03" length="0.06"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <visual name="wrist">
      <origin xyz="0.035 0 0" rpy="0 1.5707963268 0"/>
      <geometry><cylinder radius="0.028" length="0.07"/></geometry>
      <material name="fanuc_yellow"/>
    </visual>
    <collision name="j5_hub">
      <origin xyz="0 0 0" rpy="1.5707963268 0 0"/>
      <geometry><cylinder radius="0.03" length="0.06"/></geometry>
    </collision>
    <collision name="wrist">
      <origin xyz="0.035 0 0" rpy="0 1.5707963268 0"/>
      <geometry><cylinder radius="0.028" length="0.07"/></geometry>
    </collision>
  </link>

  <!-- Flange disc, face in the plane x = 0 of this frame. -->
  <link name="link_6">
    <inertial>
      <origin xyz="-0.005 0 0" rpy="0 0 0"/>
      <mass value="0.15"/>
      <inertia ixx="4.688e-05" ixy="0" ixz="0" iyy="2.469e-05" iyz="0" izz="2.469e-05"/>
    </inertial>
    <visual name="flange_disc">
      <origin xyz="-0.005 0 0" rpy="0 1.5707963268 0"/>
      <geometry><cylinder radius="0.025" length="0.01"/></geometry>
      <material name="flange_steel"/>
    </visual>
    <collision name="flange_disc">
      <origin xyz="-0.005 0 0" rpy="0 1.5707963268 0"/>
      <geometry><cylinder radius="0.025" length="0.01"/></geometry>
    </collision>
  </link>

  <!-- Frames without mass: FANUC World (at the J2 axis height), faceplate and tool0. -->
  <link name="base"/>
  <link name="flange"/>
  <link name="tool0"/>

  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="link_1"/>
    <origin xyz="0 0 0.330" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <!-- -170 / +170 deg, 350 deg/s -->
    <limit lower="-2.967059728" upper="2.967059728" velocity="6.108652382" effort="150"/>
  </joint>

  <joint name="joint_2" type="revolute">
    <parent link="link_1"/>
    <child link="link_2"/>
    <origin xyz="0.075 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <!-- -60 / +140 deg, 350 deg/s -->
    <limit lower="-1.047197551" upper="2.443460953" velocity="6.108652382" effort="150"/>
  </joint>

  <joint name="joint_3" type="revolute">
    <parent link="link_2"/>
    <child link="link_3"/>
    <origin xyz="0 0 0.300" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <!-- -142 / +230 deg, 400 deg/s -->
    <limit lower="-2.478367538" upper="4.014257280" velocity="6.981317008" effort="80"/>
  </joint>

  <joint name="joint_4" type="revolute">
    <parent link="link_3"/>
    <child link="link_4"/>
    <origin xyz="0 0 0.075" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <!-- -190 / +190 deg, 450 deg/s -->
    <limit lower="-3.316125579" upper="3.316125579" velocity="7.853981634" effort="12"/>
  </joint>

  <joint name="joint_5" type="revolute">
    <parent link="link_4"/>
    <child link="link_5"/>
    <origin xyz="0.320 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <!-- -120 / +120 deg, 450 deg/s -->
    <limit lower="-2.094395102" upper="2.094395102" velocity="7.853981634" effort="12"/>
  </joint>

  <joint name="joint_6" type="revolute">
    <parent link="link_5"/>
    <child link="link_6"/>
    <origin xyz="0.080 0 0" rpy="0 0 0"/>
    <axis xyz="-1 0 0"/>
    <!-- -360 / +360 deg, 720 deg/s -->
    <limit lower="-6.283185307" upper="6.283185307" velocity="12.566370614" effort="7"/>
  </joint>

  <!-- FANUC World: base_link raised to the height of the J2 axis. -->
  <joint name="base_link-base" type="fixed">
    <parent link="base_link"/>
    <child link="base"/>
    <origin xyz="0 0 0.330" rpy="0 0 0"/>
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
