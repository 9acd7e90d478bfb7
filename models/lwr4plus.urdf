<?xml version="1.0"?>
<!--
  KUKA LWR 4+ for the `grinding` project (Drake / pydrake).
  Sources and corrections: see models/README.md next to this file.
  - Kinematics, limits, axis signs, link frames: CentroEPiaggio/kuka-lwr
    lwr_description/model/kuka_lwr.urdf.xacro (same segment lengths in
    kuka-isir/rtt_lwr lwr_description/urdf/lwr.urdf.xacro).
  - Inertials: CentroEPiaggio box approximations (masses and COMs as published;
    box tensors re-oriented so the long box side lies along the segment, z).
  - No collision geometry on purpose: contact is only disc <-> wall.
  - No world joint: the station builder welds lwr_base_link to the world.
  Units: m, kg, kg.m^2, rad, rad/s, N.m.
-->
<robot name="lwr4plus" xmlns:drake="http://drake.mit.edu">

  <material name="lwr_orange">
    <color rgba="1.0 0.42 0.04 1.0"/>
  </material>
  <material name="lwr_grey">
    <color rgba="0.6 0.6 0.62 1.0"/>
  </material>
  <material name="lwr_dark_grey">
    <color rgba="0.25 0.25 0.27 1.0"/>
  </material>

  <!-- ================================================================ base -->
  <!-- Cylinder r 0.06, h 0.11, 2.0 kg, COM at mid-height; axis along z. -->
  <link name="lwr_base_link">
    <inertial>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.0038166666666666666" ixy="0" ixz="0"
               iyy="0.0038166666666666666" iyz="0"
               izz="0.0036"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.07" length="0.11"/>
      </geometry>
      <material name="lwr_dark_grey"/>
    </visual>
  </link>

  <!-- ===================================================== joint 1 (A1) -->
  <joint name="lwr_joint_1" type="revolute">
    <parent link="lwr_base_link"/>
    <child link="lwr_link_1"/>
    <origin xyz="0 0 0.11" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <!-- +-170 deg, 110 deg/s, 176 N.m -->
    <limit lower="-2.9670597283903604" upper="2.9670597283903604"
           velocity="1.9198621771937625" effort="176"/>
    <dynamics damping="0"/>
  </joint>

  <!-- Link 1: joint 1 (z = 0) to joint 2 axis (z = 0.2005). -->
  <link name="lwr_link_1">
    <inertial>
      <origin xyz="0 -0.06 0.13" rpy="0 0 0"/>
      <mass value="2.35"/>
      <inertia ixx="0.016058333333333334" ixy="0" ixz="0"
               iyy="0.013943333333333335" iyz="0"
               izz="0.003525"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10025" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.06" length="0.2005"/>
      </geometry>
      <material name="lwr_orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.2005" rpy="0 0 0"/>
      <geometry>
        <sphere radius="0.06"/>
      </geometry>
      <material name="lwr_orange"/>
    </visual>
  </link>

  <!-- ===================================================== joint 2 (A2) -->
  <joint name="lwr_joint_2" type="revolute">
    <parent link="lwr_link_1"/>
    <child link="lwr_link_2"/>
    <origin xyz="0 0 0.2005" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <!-- +-120 deg, 110 deg/s, 176 N.m -->
    <limit lower="-2.0943951023931953" upper="2.0943951023931953"
           velocity="1.9198621771937625" effort="176"/>
    <dynamics damping="0"/>
  </joint>

  <!-- Link 2: joint 2 axis (z = 0) to joint 3 (z = 0.20). -->
  <link name="lwr_link_2">
    <inertial>
      <origin xyz="0 0.06 0.07" rpy="0 0 0"/>
      <mass value="2.35"/>
      <inertia ixx="0.016058333333333334" ixy="0" ixz="0"
               iyy="0.013943333333333335" iyz="0"
               izz="0.003525"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.06" length="0.20"/>
      </geometry>
      <material name="lwr_orange"/>
    </visual>
  </link>

  <!-- ============================================ joint 3 (E1, redundant) -->
  <joint name="lwr_joint_3" type="revolute">
    <parent link="lwr_link_2"/>
    <child link="lwr_link_3"/>
    <origin xyz="0 0 0.20" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <!-- +-170 deg, 128 deg/s, 100 N.m -->
    <limit lower="-2.9670597283903604" upper="2.9670597283903604"
           velocity="2.234021442552742" effort="100"/>
    <dynamics damping="0"/>
  </joint>

  <!-- Link 3: joint 3 (z = 0) to joint 4 axis (z = 0.20). -->
  <link name="lwr_link_3">
    <inertial>
      <origin xyz="0 0.06 0.13" rpy="0 0 0"/>
      <mass value="2.35"/>
      <inertia ixx="0.016058333333333334" ixy="0" ixz="0"
               iyy="0.013943333333333335" iyz="0"
               izz="0.003525"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.06" length="0.20"/>
      </geometry>
      <material name="lwr_orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.20" rpy="0 0 0"/>
      <geometry>
        <sphere radius="0.06"/>
      </geometry>
      <material name="lwr_orange"/>
    </visual>
  </link>

  <!-- ===================================================== joint 4 (A3) -->
  <joint name="lwr_joint_4" type="revolute">
    <parent link="lwr_link_3"/>
    <child link="lwr_link_4"/>
    <origin xyz="0 0 0.20" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <!-- +-120 deg, 128 deg/s, 100 N.m -->
    <limit lower="-2.0943951023931953" upper="2.0943951023931953"
           velocity="2.234021442552742" effort="100"/>
    <dynamics damping="0"/>
  </joint>

  <!-- Link 4: joint 4 axis (z = 0) to joint 5 (z = 0.20). -->
  <link name="lwr_link_4">
    <inertial>
      <origin xyz="0 -0.06 0.07" rpy="0 0 0"/>
      <mass value="2.35"/>
      <inertia ixx="0.016058333333333334" ixy="0" ixz="0"
               iyy="0.013943333333333335" iyz="0"
               izz="0.003525"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.10" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.06" length="0.20"/>
      </geometry>
      <material name="lwr_orange"/>
    </visual>
  </link>

  <!-- ===================================================== joint 5 (A4) -->
  <joint name="lwr_joint_5" type="revolute">
    <parent link="lwr_link_4"/>
    <child link="lwr_link_5"/>
    <origin xyz="0 0 0.20" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <!-- +-170 deg, 204 deg/s, 100 N.m -->
    <limit lower="-2.9670597283903604" upper="2.9670597283903604"
           velocity="3.5604716740684323" effort="100"/>
    <dynamics damping="0"/>
  </joint>

  <!-- Link 5: joint 5 (z = 0) to joint 6 axis (z = 0.19). -->
  <link name="lwr_link_5">
    <inertial>
      <origin xyz="0 0 0.124" rpy="0 0 0"/>
      <mass value="2.35"/>
      <inertia ixx="0.014864533333333334" ixy="0" ixz="0"
               iyy="0.012749533333333334" iyz="0"
               izz="0.003525"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.095" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.055" length="0.19"/>
      </geometry>
      <material name="lwr_orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.19" rpy="0 0 0"/>
      <geometry>
        <sphere radius="0.06"/>
      </geometry>
      <material name="lwr_orange"/>
    </visual>
  </link>

  <!-- ===================================================== joint 6 (A5) -->
  <joint name="lwr_joint_6" type="revolute">
    <parent link="lwr_link_5"/>
    <child link="lwr_link_6"/>
    <origin xyz="0 0 0.19" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <!-- +-120 deg, 184 deg/s, 38 N.m -->
    <limit lower="-2.0943951023931953" upper="2.0943951023931953"
           velocity="3.2114058236695664" effort="38"/>
    <dynamics damping="0"/>
  </joint>

  <!-- Link 6 (wrist): joint 6 axis (z = 0) to joint 7 / flange (z = 0.078).
       Cube 0.125 m, 1.1 kg. -->
  <link name="lwr_link_6">
    <inertial>
      <origin xyz="0 0 0.0625" rpy="0 0 0"/>
      <mass value="1.1"/>
      <inertia ixx="0.0028645833333333336" ixy="0" ixz="0"
               iyy="0.0028645833333333336" iyz="0"
               izz="0.0028645833333333336"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.032" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.05" length="0.064"/>
      </geometry>
      <material name="lwr_grey"/>
    </visual>
  </link>

  <!-- ===================================================== joint 7 (A6) -->
  <!-- Joint 7 frame is placed at the flange face (z axis is the joint axis,
       so its position along z does not change the kinematics). -->
  <joint name="lwr_joint_7" type="revolute">
    <parent link="lwr_link_6"/>
    <child link="lwr_link_7"/>
    <origin xyz="0 0 0.078" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <!-- +-170 deg, 184 deg/s, 38 N.m -->
    <limit lower="-2.9670597283903604" upper="2.9670597283903604"
           velocity="3.2114058236695664" effort="38"/>
    <dynamics damping="0"/>
  </joint>

  <!-- Link 7 (flange plate): frame at the flange face. Cube 0.1 m, 0.25 kg. -->
  <link name="lwr_link_7">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.25"/>
      <inertia ixx="0.00041666666666666675" ixy="0" ixz="0"
               iyy="0.00041666666666666675" iyz="0"
               izz="0.00041666666666666675"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.007" rpy="0 0 0"/>
      <geometry>
        <cylinder radius="0.0315" length="0.014"/>
      </geometry>
      <material name="lwr_dark_grey"/>
    </visual>
  </link>

  <!-- ============================================================ flange -->
  <!-- Massless frame link at the tool mounting face; z out of the flange. -->
  <joint name="lwr_flange_joint" type="fixed">
    <parent link="lwr_link_7"/>
    <child link="lwr_flange"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="lwr_flange"/>

  <!-- ========================================================= actuators -->
  <!-- One Drake JointActuator per joint; effort limit = joint limit effort. -->
  <transmission name="lwr_transmission_1">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="lwr_joint_1"/>
    <actuator name="lwr_motor_1">
      <drake:rotor_inertia value="7.8125e-06"/>
      <drake:gear_ratio value="160"/>
    </actuator>
  </transmission>
  <transmission name="lwr_transmission_2">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="lwr_joint_2"/>
    <actuator name="lwr_motor_2">
      <drake:rotor_inertia value="7.8125e-06"/>
      <drake:gear_ratio value="160"/>
    </actuator>
  </transmission>
  <transmission name="lwr_transmission_3">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="lwr_joint_3"/>
    <actuator name="lwr_motor_3">
      <drake:rotor_inertia value="5.8594e-06"/>
      <drake:gear_ratio value="160"/>
    </actuator>
  </transmission>
  <transmission name="lwr_transmission_4">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="lwr_joint_4"/>
    <actuator name="lwr_motor_4">
      <drake:rotor_inertia value="5.8594e-06"/>
      <drake:gear_ratio value="160"/>
    </actuator>
  </transmission>
  <transmission name="lwr_transmission_5">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="lwr_joint_5"/>
    <actuator name="lwr_motor_5">
      <drake:rotor_inertia value="3.9063e-06"/>
      <drake:gear_ratio value="160"/>
    </actuator>
  </transmission>
  <transmission name="lwr_transmission_6">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="lwr_joint_6"/>
    <actuator name="lwr_motor_6">
      <drake:rotor_inertia value="2.3437e-06"/>
      <drake:gear_ratio value="160"/>
    </actuator>
  </transmission>
  <transmission name="lwr_transmission_7">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="lwr_joint_7"/>
    <actuator name="lwr_motor_7">
      <drake:rotor_inertia value="2.3437e-06"/>
      <drake:gear_ratio value="160"/>
    </actuator>
  </transmission>

</robot>
