<?xml version="1.0"?>
<!-- KUKA LBR iiwa 14 R820: kinematic chain, joint limits and velocity limits only.
     Written for rendezvous from the public kinematic data (joint origins and axes as in the
     widely used iiwa14 URDF; limits from the datasheet). Visuals are plain primitives;
     inertias are rough placeholders (kinematics never reads them). -->
<robot name="iiwa14">
  <material name="orange"><color rgba="1.0 0.42 0.04 1.0"/></material>
  <material name="grey"><color rgba="0.4 0.4 0.4 1.0"/></material>
  <link name="world"/>
  <joint name="world_iiwa_joint" type="fixed">
    <parent link="world"/>
    <child link="iiwa_link_0"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="iiwa_link_0">
    <inertial>
      <mass value="5.0"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.07875" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1575"/></geometry>
      <material name="orange"/>
    </visual>
    <visual>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <joint name="iiwa_joint_1" type="revolute">
    <parent link="iiwa_link_0"/>
    <child link="iiwa_link_1"/>
    <origin xyz="0 0 0.1575" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" effort="300" velocity="1.483"/>
  </joint>
  <link name="iiwa_link_1">
    <inertial>
      <mass value="4.0"/>
      <inertia ixx="0.04" ixy="0" ixz="0" iyy="0.04" iyz="0" izz="0.04"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2025"/></geometry>
      <material name="orange"/>
    </visual>
    <visual>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <joint name="iiwa_joint_2" type="revolute">
    <parent link="iiwa_link_1"/>
    <child link="iiwa_link_2"/>
    <origin xyz="0 0 0.2025" rpy="1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0944" upper="2.0944" effort="300" velocity="1.483"/>
  </joint>
  <link name="iiwa_link_2">
    <inertial>
      <mass value="4.0"/>
      <inertia ixx="0.04" ixy="0" ixz="0" iyy="0.04" iyz="0" izz="0.04"/>
    </inertial>
    <visual>
      <origin xyz="0 0.10225 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2045"/></geometry>
      <material name="orange"/>
    </visual>
    <visual>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <joint name="iiwa_joint_3" type="revolute">
    <parent link="iiwa_link_2"/>
    <child link="iiwa_link_3"/>
    <origin xyz="0 0.2045 0" rpy="1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" effort="300" velocity="1.745"/>
  </joint>
  <link name="iiwa_link_3">
    <inertial>
      <mass value="3.0"/>
      <inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10775" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2155"/></geometry>
      <material name="orange"/>
    </visual>
    <visual>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <joint name="iiwa_joint_4" type="revolute">
    <parent link="iiwa_link_3"/>
    <child link="iiwa_link_4"/>
    <origin xyz="0 0 0.2155" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0944" upper="2.0944" effort="300" velocity="1.309"/>
  </joint>
  <link name="iiwa_link_4">
    <inertial>
      <mass value="2.7"/>
      <inertia ixx="0.027" ixy="0" ixz="0" iyy="0.027" iyz="0" izz="0.027"/>
    </inertial>
    <visual>
      <origin xyz="0 0.09225 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1845"/></geometry>
      <material name="orange"/>
    </visual>
    <visual>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <joint name="iiwa_joint_5" type="revolute">
    <parent link="iiwa_link_4"/>
    <child link="iiwa_link_5"/>
    <origin xyz="0 0.1845 0" rpy="-1.5707963267948966 3.141592653589793 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" effort="300" velocity="2.269"/>
  </joint>
  <link name="iiwa_link_5">
    <inertial>
      <mass value="1.7"/>
      <inertia ixx="0.017" ixy="0" ixz="0" iyy="0.017" iyz="0" izz="0.017"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10775" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.2155"/></geometry>
      <material name="orange"/>
    </visual>
    <visual>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <joint name="iiwa_joint_6" type="revolute">
    <parent link="iiwa_link_5"/>
    <child link="iiwa_link_6"/>
    <origin xyz="0 0 0.2155" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0944" upper="2.0944" effort="300" velocity="2.356"/>
  </joint>
  <link name="iiwa_link_6">
    <inertial>
      <mass value="1.8"/>
      <inertia ixx="0.018" ixy="0" ixz="0" iyy="0.018" iyz="0" izz="0.018"/>
    </inertial>
    <visual>
      <origin xyz="0 0.0405 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.081"/></geometry>
      <material name="orange"/>
    </visual>
    <visual>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <joint name="iiwa_joint_7" type="revolute">
    <parent link="iiwa_link_6"/>
    <child link="iiwa_link_7"/>
    <origin xyz="0 0.081 0" rpy="-1.5707963267948966 3.141592653589793 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.05433" upper="3.05433" effort="300" velocity="2.356"/>
  </joint>
  <link name="iiwa_link_7">
    <inertial>
      <mass value="0.3"/>
      <inertia ixx="0.003" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.003"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.045"/></geometry>
      <material name="orange"/>
    </visual>
    <visual>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="grey"/>
    </visual>
  </link>
  <joint name="iiwa_joint_ee" type="fixed">
    <parent link="iiwa_link_7"/>
    <child link="iiwa_link_ee_kuka"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
  </joint>
  <link name="iiwa_link_ee_kuka"/>
</robot>
