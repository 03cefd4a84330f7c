<?xml version="1.0"?>
<!-- Two-arm humanoid of the paper (Fig. 2 / Table I), reconstructed as in DESIGN.md section 2.
     World/base frame at the centre between the shoulders: x to the robot's right, y forward, z up.
     Zero pose: both arms hang straight down. Right arm q1..q7, left arm q8..q14.
     Contact frames are massless links attached by fixed joints whose names start with
     "rigid_contact_" (6-DOF hand grasp) or "point_contact_" (3-DOF fingertip), in file order.
     The "shoulder" links carry the shoulder inertia of Table I (0.2 kg m^2 about the q1 axis, no mass).
     Start pose of the paper's experiment (sec. VII: lower arms pointing forward, q4 = q11 = 90 deg),
     read by fmu_controller.robot.documented_q0:
     q0 = [0, 0, 0, 90, 0, 0, 0, 0, 0, 0, 90, 0, 0, 0] deg -->
<robot name="two_arm_humanoid">
  <link name="shoulders"/>
  <joint name="q1_r_shoulder_pitch" type="revolute">
    <parent link="shoulders"/>
    <child link="r_shoulder"/>
    <origin xyz="0.2 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="1000" velocity="20"/>
  </joint>
  <link name="r_shoulder">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.0"/>
      <inertia ixx="0.2" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="q2_r_shoulder_roll" type="revolute">
    <parent link="r_shoulder"/>
    <child link="r_shoulder_roll_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="1000" velocity="20"/>
  </joint>
  <link name="r_shoulder_roll_link"/>
  <joint name="q3_r_upper_arm_twist" type="revolute">
    <parent link="r_shoulder_roll_link"/>
    <child link="r_upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="1000" velocity="20"/>
  </joint>
  <link name="r_upper_arm">
    <inertial>
      <origin xyz="0 0 -0.2" rpy="0 0 0"/>
      <mass value="7.0"/>
      <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.001"/>
    </inertial>
  </link>
  <joint name="q4_r_elbow" type="revolute">
    <parent link="r_upper_arm"/>
    <child link="r_elbow_link"/>
    <origin xyz="0 0 -0.4" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="1000" velocity="20"/>
  </joint>
  <link name="r_elbow_link"/>
  <joint name="q5_r_forearm_twist" type="revolute">
    <parent link="r_elbow_link"/>
    <child link="r_forearm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="1000" velocity="20"/>
  </joint>
  <link name="r_forearm">
    <inertial>
      <origin xyz="0 0 -0.2" rpy="0 0 0"/>
      <mass value="7.0"/>
      <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.001"/>
    </inertial>
  </link>
  <joint name="q6_r_wrist_pitch" type="revolute">
    <parent link="r_forearm"/>
    <child link="r_wrist_link"/>
    <origin xyz="0 0 -0.4" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="1000" velocity="20"/>
  </joint>
  <link name="r_wrist_link"/>
  <joint name="q7_r_wrist_yaw" type="revolute">
    <parent link="r_wrist_link"/>
    <child link="r_hand"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="1000" velocity="20"/>
  </joint>
  <link name="r_hand">
    <inertial>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.008" ixy="0" ixz="0" iyy="0.008" iyz="0" izz="0.008"/>
    </inertial>
  </link>
  <joint name="r_grasp_fixed" type="fixed">
    <parent link="r_hand"/>
    <child link="rigid_contact_right"/>
    <origin xyz="0 0 -0.1" rpy="0 0 0"/>
  </joint>
  <link name="rigid_contact_right"/>
  <joint name="q8_l_shoulder_pitch" type="revolute">
    <parent link="shoulders"/>
    <child link="l_shoulder"/>
    <origin xyz="-0.2 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="1000" velocity="20"/>
  </joint>
  <link name="l_shoulder">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.0"/>
      <inertia ixx="0.2" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="q9_l_shoulder_roll" type="revolute">
    <parent link="l_shoulder"/>
    <child link="l_shoulder_roll_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="1000" velocity="20"/>
  </joint>
  <link name="l_shoulder_roll_link"/>
  <joint name="q10_l_upper_arm_twist" type="revolute">
    <parent link="l_shoulder_roll_link"/>
    <child link="l_upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="1000" velocity="20"/>
  </joint>
  <link name="l_upper_arm">
    <inertial>
      <origin xyz="0 0 -0.2" rpy="0 0 0"/>
      <mass value="7.0"/>
      <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.001"/>
    </inertial>
  </link>
  <joint name="q11_l_elbow" type="revolute">
    <parent link="l_upper_arm"/>
    <child link="l_elbow_link"/>
    <origin xyz="0 0 -0.4" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="1000" velocity="20"/>
  </joint>
  <link name="l_elbow_link"/>
  <joint name="q12_l_forearm_twist" type="revolute">
    <parent link="l_elbow_link"/>
    <child link="l_forearm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="1000" velocity="20"/>
  </joint>
  <link name="l_forearm">
    <inertial>
      <origin xyz="0 0 -0.2" rpy="0 0 0"/>
      <mass value="7.0"/>
      <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.001"/>
    </inertial>
  </link>
  <joint name="q13_l_wrist_pitch" type="revolute">
    <parent link="l_forearm"/>
    <child link="l_wrist_link"/>
    <origin xyz="0 0 -0.4" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="1000" velocity="20"/>
  </joint>
  <link name="l_wrist_link"/>
  <joint name="q14_l_wrist_yaw" type="revolute">
    <parent link="l_wrist_link"/>
    <child link="l_hand"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-3.14159" upper="3.14159" effort="1000" velocity="20"/>
  </joint>
  <link name="l_hand">
    <inertial>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.008" ixy="0" ixz="0" iyy="0.008" iyz="0" izz="0.008"/>
    </inertial>
  </link>
  <joint name="l_grasp_fixed" type="fixed">
    <parent link="l_hand"/>
    <child link="rigid_contact_left"/>
    <origin xyz="0 0 -0.1" rpy="0 0 0"/>
  </joint>
  <link name="rigid_contact_left"/>
</robot>
