<?xml version="1.0"?>
<!--
  KUKA LBR iiwa 7 R800 with primitive collision shapes, for the umanip_ros simulator.

  Kinematics follow lbr_description (lbr_fri_ros2_stack): base to A2 0.340 m, A2 to A4 0.400 m,
  A4 to A6 0.400 m, A6 to lbr_link_ee 0.126 m (lbr_link_7 0.091 m beyond A6, lbr_link_ee
  0.035 m beyond lbr_link_7); the small y offsets of the joint frames cancel pairwise, so the
  end effector sits at (0, 0, 1.266) m in the zero configuration.  Axes A1..A7: z y z -y z y z.
  Limits from the KUKA data sheet: position (rad), velocity (rad/s), torque (N m).
  Masses sum to 23.9 kg (lbr_link_0 .. lbr_link_7); inertias are those of solid cylinders of
  the collision shapes' size.  umanip_ros/core/iiwa7.py holds the same chain in numpy and
  test/core/test_iiwa7.py checks that the two agree.
  Not the iiwa 14 of pybullet_data.
-->
<robot name="iiwa7">
  <material name="grey"><color rgba="0.6 0.6 0.6 1"/></material>
  <material name="orange"><color rgba="1.0 0.5 0.1 1"/></material>
  <link name="lbr_link_0">
    <inertial>
      <origin xyz="0 0 0.07375" rpy="0 0 0"/>
      <mass value="4.8"/>
      <inertia ixx="0.018422" ixy="0" ixz="0" iyy="0.018422" iyz="0" izz="0.019440"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.07375" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.1475"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.07375" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.1475"/></geometry>
    </collision>
  </link>
  <joint name="lbr_A1" type="revolute">
    <parent link="lbr_link_0"/>
    <child link="lbr_link_1"/>
    <origin xyz="0 0 0.1475" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" velocity="1.710423" effort="176"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <link name="lbr_link_1">
    <inertial>
      <origin xyz="0 -0.02 0.11" rpy="0 0 0"/>
      <mass value="3.4"/>
      <inertia ixx="0.014664" ixy="0" ixz="0" iyy="0.014664" iyz="0" izz="0.008330"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.09625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.1925"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.09625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.1925"/></geometry>
    </collision>
  </link>
  <joint name="lbr_A2" type="revolute">
    <parent link="lbr_link_1"/>
    <child link="lbr_link_2"/>
    <origin xyz="0 -0.0105 0.1925" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" velocity="1.710423" effort="176"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <link name="lbr_link_2">
    <inertial>
      <origin xyz="0 0.03 0.09" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.018577" ixy="0" ixz="0" iyy="0.018577" iyz="0" izz="0.008450"/>
    </inertial>
    <visual>
      <origin xyz="0 0.0105 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0.0105 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0.0105 0.10375" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.2075"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0.0105 0.10375" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.2075"/></geometry>
    </collision>
  </link>
  <joint name="lbr_A3" type="revolute">
    <parent link="lbr_link_2"/>
    <child link="lbr_link_3"/>
    <origin xyz="0 0.0105 0.2075" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" velocity="1.745329" effort="110"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <link name="lbr_link_3">
    <inertial>
      <origin xyz="0 0.02 0.11" rpy="0 0 0"/>
      <mass value="3.4"/>
      <inertia ixx="0.014091" ixy="0" ixz="0" iyy="0.014091" iyz="0" izz="0.007183"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.09625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.1925"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.09625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.1925"/></geometry>
    </collision>
  </link>
  <joint name="lbr_A4" type="revolute">
    <parent link="lbr_link_3"/>
    <child link="lbr_link_4"/>
    <origin xyz="0 0.0105 0.1925" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.094395" upper="2.094395" velocity="2.268928" effort="110"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <link name="lbr_link_4">
    <inertial>
      <origin xyz="0 -0.03 0.09" rpy="0 0 0"/>
      <mass value="4"/>
      <inertia ixx="0.018577" ixy="0" ixz="0" iyy="0.018577" iyz="0" izz="0.008450"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.0105 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 -0.0105 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 -0.0105 0.10375" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.2075"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 -0.0105 0.10375" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.2075"/></geometry>
    </collision>
  </link>
  <joint name="lbr_A5" type="revolute">
    <parent link="lbr_link_4"/>
    <child link="lbr_link_5"/>
    <origin xyz="0 -0.0105 0.2075" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.967060" upper="2.967060" velocity="2.443461" effort="110"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <link name="lbr_link_5">
    <inertial>
      <origin xyz="0 -0.02 0.08" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.005982" ixy="0" ixz="0" iyy="0.005982" iyz="0" izz="0.002700"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.09625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1925"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.09625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1925"/></geometry>
    </collision>
  </link>
  <joint name="lbr_A6" type="revolute">
    <parent link="lbr_link_5"/>
    <child link="lbr_link_6"/>
    <origin xyz="0 -0.0707 0.1925" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.094395" upper="2.094395" velocity="3.141593" effort="40"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <link name="lbr_link_6">
    <inertial>
      <origin xyz="0 0.06 0.01" rpy="0 0 0"/>
      <mass value="2.4"/>
      <inertia ixx="0.005915" ixy="0" ixz="0" iyy="0.005915" iyz="0" izz="0.005070"/>
    </inertial>
    <visual>
      <origin xyz="0 0.0707 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.065"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0.0707 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.065"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0.0707 0.0455" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.091"/></geometry>
      <material name="orange"/>
    </visual>
    <collision>
      <origin xyz="0 0.0707 0.0455" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.091"/></geometry>
    </collision>
  </link>
  <joint name="lbr_A7" type="revolute">
    <parent link="lbr_link_6"/>
    <child link="lbr_link_7"/>
    <origin xyz="0 0.0707 0.091" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.054326" upper="3.054326" velocity="3.141593" effort="40"/>
    <dynamics damping="0.5" friction="0.0"/>
  </joint>
  <link name="lbr_link_7">
    <inertial>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.000291" ixy="0" ixz="0" iyy="0.000291" iyz="0" izz="0.000500"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0175" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.035"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0175" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.035"/></geometry>
    </collision>
  </link>
  <joint name="lbr_joint_ee" type="fixed">
    <parent link="lbr_link_7"/>
    <child link="lbr_link_ee"/>
    <origin xyz="0 0 0.035" rpy="0 0 0"/>
  </joint>
  <!-- a token mass: pybullet gives a link without inertial data 1 kg -->
  <link name="lbr_link_ee">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.001"/>
      <inertia ixx="1e-07" ixy="0" ixz="0" iyy="1e-07" iyz="0" izz="1e-07"/>
    </inertial>
  </link>
  <!-- The simulator's tool: a thin stylus along the flange normal, the point-like end effector
       of the planar task (not part of the arm's 23.9 kg; its payload) -->
  <joint name="tool_joint_stylus" type="fixed">
    <parent link="lbr_link_ee"/>
    <child link="tool_stylus"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool_stylus">
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="0.000028" ixy="0" ixz="0" iyy="0.000028" iyz="0" izz="0.0000025"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="0.08"/></geometry>
      <material name="grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="0.08"/></geometry>
    </collision>
  </link>
</robot>
