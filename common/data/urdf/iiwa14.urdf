<?xml version="1.0"?>
<!-- KUKA LBR iiwa 14 R820 for rendezvous: joint origins and axes as in the widely used
     iiwa14 URDF; position and velocity limits, and the torque limits (effort: 320, 320,
     176, 176, 110, 40, 40 N·m), from KUKA's LBR iiwa brochure. Link masses, centres of mass
     and inertias (the physics plant reads them; the kinematics never does) are those of
     Drake's iiwa14 model (RobotLocomotion/drake, manipulation/models/iiwa_description,
     whose link frames are these; its comments list KUKA's CAD masses, which it raises
     somewhat: 3.95, 3.18, 2.74, 1.69, 1.8, 0.31 kg for links 2-7). Visuals are plain
     primitives. The collision geometry is each link a capsule of radius 0.07 m about the
     segment between its joint origin and the next (the end effector after link 7): URDF
     has no capsule, so each is written as its exact union, a cylinder and a sphere at each
     end (the next link's sphere closes this one's). Pinocchio reads it (common.world:
     the distances to obstacles, between the robots and between the arm's own links);
     the MuJoCo plant leaves it out (its arm is the visuals, as before). -->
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
      <origin xyz="-0.1 0 0.07" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.03"/>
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
    <collision name="iiwa_link_0_segment">
      <origin xyz="0 0 0.07875" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.1575"/></geometry>
    </collision>
    <collision name="iiwa_link_0_joint">
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
  </link>
  <joint name="iiwa_joint_1" type="revolute">
    <parent link="iiwa_link_0"/>
    <child link="iiwa_link_1"/>
    <origin xyz="0 0 0.1575" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" effort="320" velocity="1.483"/>
  </joint>
  <link name="iiwa_link_1">
    <inertial>
      <origin xyz="0 -0.03 0.12" rpy="0 0 0"/>
      <mass value="5.76"/>
      <inertia ixx="0.033" ixy="0" ixz="0" iyy="0.0333" iyz="0" izz="0.0123"/>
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
    <collision name="iiwa_link_1_segment">
      <origin xyz="0 0 0.10125" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2025"/></geometry>
    </collision>
    <collision name="iiwa_link_1_joint">
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
  </link>
  <joint name="iiwa_joint_2" type="revolute">
    <parent link="iiwa_link_1"/>
    <child link="iiwa_link_2"/>
    <origin xyz="0 0 0.2025" rpy="1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0944" upper="2.0944" effort="320" velocity="1.483"/>
  </joint>
  <link name="iiwa_link_2">
    <inertial>
      <origin xyz="0.0003 0.059 0.042" rpy="0 0 0"/>
      <mass value="6.35"/>
      <inertia ixx="0.0305" ixy="0" ixz="0" iyy="0.0304" iyz="0" izz="0.011"/>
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
    <collision name="iiwa_link_2_segment">
      <origin xyz="0 0.10225 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2045"/></geometry>
    </collision>
    <collision name="iiwa_link_2_joint">
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
  </link>
  <joint name="iiwa_joint_3" type="revolute">
    <parent link="iiwa_link_2"/>
    <child link="iiwa_link_3"/>
    <origin xyz="0 0.2045 0" rpy="1.5707963267948966 0 3.141592653589793"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" effort="176" velocity="1.745"/>
  </joint>
  <link name="iiwa_link_3">
    <inertial>
      <origin xyz="0 0.03 0.13" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="0.025" ixy="0" ixz="0" iyy="0.0238" iyz="0" izz="0.0076"/>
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
    <collision name="iiwa_link_3_segment">
      <origin xyz="0 0 0.10775" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2155"/></geometry>
    </collision>
    <collision name="iiwa_link_3_joint">
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
  </link>
  <joint name="iiwa_joint_4" type="revolute">
    <parent link="iiwa_link_3"/>
    <child link="iiwa_link_4"/>
    <origin xyz="0 0 0.2155" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0944" upper="2.0944" effort="176" velocity="1.309"/>
  </joint>
  <link name="iiwa_link_4">
    <inertial>
      <origin xyz="0 0.067 0.034" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="0.017" ixy="0" ixz="0" iyy="0.0164" iyz="0" izz="0.006"/>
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
    <collision name="iiwa_link_4_segment">
      <origin xyz="0 0.09225 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.07" length="0.1845"/></geometry>
    </collision>
    <collision name="iiwa_link_4_joint">
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
  </link>
  <joint name="iiwa_joint_5" type="revolute">
    <parent link="iiwa_link_4"/>
    <child link="iiwa_link_5"/>
    <origin xyz="0 0.1845 0" rpy="-1.5707963267948966 3.141592653589793 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" effort="110" velocity="2.269"/>
  </joint>
  <link name="iiwa_link_5">
    <inertial>
      <origin xyz="0.0001 0.021 0.076" rpy="0 0 0"/>
      <mass value="3.5"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.0087" iyz="0" izz="0.00449"/>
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
    <collision name="iiwa_link_5_segment">
      <origin xyz="0 0 0.10775" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.2155"/></geometry>
    </collision>
    <collision name="iiwa_link_5_joint">
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
  </link>
  <joint name="iiwa_joint_6" type="revolute">
    <parent link="iiwa_link_5"/>
    <child link="iiwa_link_6"/>
    <origin xyz="0 0 0.2155" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.0944" upper="2.0944" effort="40" velocity="2.356"/>
  </joint>
  <link name="iiwa_link_6">
    <inertial>
      <origin xyz="0 0.0006 0.0004" rpy="0 0 0"/>
      <mass value="1.8"/>
      <inertia ixx="0.0049" ixy="0" ixz="0" iyy="0.0047" iyz="0" izz="0.0036"/>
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
    <collision name="iiwa_link_6_segment">
      <origin xyz="0 0.0405 0" rpy="-1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.07" length="0.081"/></geometry>
    </collision>
    <collision name="iiwa_link_6_joint">
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
  </link>
  <joint name="iiwa_joint_7" type="revolute">
    <parent link="iiwa_link_6"/>
    <child link="iiwa_link_7"/>
    <origin xyz="0 0.081 0" rpy="-1.5707963267948966 3.141592653589793 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.05433" upper="3.05433" effort="40" velocity="2.356"/>
  </joint>
  <link name="iiwa_link_7">
    <inertial>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <mass value="1.2"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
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
    <collision name="iiwa_link_7_segment">
      <origin xyz="0 0 0.0225" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.045"/></geometry>
    </collision>
    <collision name="iiwa_link_7_joint">
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
    <collision name="iiwa_link_7_flange">
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
  </link>
  <joint name="iiwa_joint_ee" type="fixed">
    <parent link="iiwa_link_7"/>
    <child link="iiwa_link_ee_kuka"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/>
  </joint>
  <link name="iiwa_link_ee_kuka"/>
</robot>
