<?xml version="1.0" encoding="utf-8"?>
<!--
  aerialmanip: the aerial manipulator of the thesis "Teleoperation and control of an
  aerial manipulator using a virtual reality system" (Table 4.1, Table 3.1).

  Frames: the base link is the UAV body B, FLU (x forward, y left, z up), origin at the
  body's centre of mass. Load with a free-flyer root (nq = 9, nv = 8, total mass 2.7 kg).

  Body: 2.5 kg, inertia diag(0.028, 0.053, 0.029) kg m^2 (Table 4.1's digits; the printed
  2.8e-7 ... kg m^2 is physically impossible for 2.5 kg, see docs/errata.md).

  Rotors: X layout, PX4 numbering, centre-to-rotor arm 0.25 m, 0.03 m above the body
  origin. Spin directions and thrust parameters are in RotorS-style <gazebo> motor-model
  blocks at the end of this file: thrust f = motorConstant * omega^2 (N), yaw reaction
  torque = -s * momentConstant * f (N m) with s = +1 for ccw (seen from above), -1 for cw.
  f_max = 2.0e-5 * 822^2 = 13.5 N per rotor, 54 N in all: thrust-to-weight 2.04.

  Arm (Table 3.1): mount 0.05 m below the body origin (the DH frame 0), the static DH
  offset a0 = 0.03 m toward -x_B (DH x0 = -x_B), then link 1 (l1 = 0.125 m) and link 2
  (l2 = 0.10 m), 100 g each, uniform rods of radius 0.01 m with the centre of mass at
  mid-length. Both joints turn about -y_B: q = 0 hangs straight down, a positive angle
  swings the arm forward (toward +x_B). The frame `ee` is the tip of link 2.

  Contact (collision-only, no mass): four foot spheres of radius 0.015 m at (+-0.1, +-0.1,
  -0.17) m in B (the vehicle stands 0.185 m above the ground) and the tool tip, a sphere
  of 0.012 m at `ee`.
-->
<robot name="aerial_manipulator">
  <material name="body_grey"><color rgba="0.25 0.25 0.28 1"/></material>
  <material name="rotor_ccw"><color rgba="0.20 0.55 0.90 0.55"/></material>
  <material name="rotor_cw"><color rgba="0.95 0.55 0.15 0.55"/></material>
  <material name="arm_orange"><color rgba="0.90 0.35 0.10 1"/></material>
  <material name="arm_steel"><color rgba="0.70 0.72 0.75 1"/></material>

  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.5"/>
      <inertia ixx="0.028" ixy="0" ixz="0" iyy="0.053" iyz="0" izz="0.029"/>
    </inertial>
    <visual name="body">
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.18 0.12 0.06"/></geometry>
      <material name="body_grey"/>
    </visual>
    <visual name="beam_front_right_back_left">
      <origin xyz="0 0 0.015" rpy="0 0 -0.7853981634"/>
      <geometry><box size="0.50 0.02 0.02"/></geometry>
      <material name="body_grey"/>
    </visual>
    <visual name="beam_front_left_back_right">
      <origin xyz="0 0 0.015" rpy="0 0 0.7853981634"/>
      <geometry><box size="0.50 0.02 0.02"/></geometry>
      <material name="body_grey"/>
    </visual>
    <visual name="heading_marker">
      <origin xyz="0.10 0 0.0" rpy="0 0 0"/>
      <geometry><sphere radius="0.015"/></geometry>
      <material name="arm_orange"/>
    </visual>
    <!-- Landing gear: collision-only feet (their mass is part of the body's 2.5 kg); the
         vehicle stands on them with the arm stowed (docs/world.md). -->
    <collision name="foot_front_left">
      <origin xyz="0.1 0.1 -0.17" rpy="0 0 0"/>
      <geometry><sphere radius="0.015"/></geometry>
    </collision>
    <collision name="foot_front_right">
      <origin xyz="0.1 -0.1 -0.17" rpy="0 0 0"/>
      <geometry><sphere radius="0.015"/></geometry>
    </collision>
    <collision name="foot_back_left">
      <origin xyz="-0.1 0.1 -0.17" rpy="0 0 0"/>
      <geometry><sphere radius="0.015"/></geometry>
    </collision>
    <collision name="foot_back_right">
      <origin xyz="-0.1 -0.1 -0.17" rpy="0 0 0"/>
      <geometry><sphere radius="0.015"/></geometry>
    </collision>
  </link>

  <!-- Rotors: massless frames (their mass is part of the body's 2.5 kg). -->
  <link name="rotor_0">
    <visual>
      <geometry><cylinder radius="0.127" length="0.004"/></geometry>
      <material name="rotor_ccw"/>
    </visual>
  </link>
  <joint name="rotor_0_joint" type="fixed">
    <origin xyz="0.17677669529663687 -0.17677669529663687 0.03" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="rotor_0"/>
  </joint>
  <link name="rotor_1">
    <visual>
      <geometry><cylinder radius="0.127" length="0.004"/></geometry>
      <material name="rotor_ccw"/>
    </visual>
  </link>
  <joint name="rotor_1_joint" type="fixed">
    <origin xyz="-0.17677669529663687 0.17677669529663687 0.03" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="rotor_1"/>
  </joint>
  <link name="rotor_2">
    <visual>
      <geometry><cylinder radius="0.127" length="0.004"/></geometry>
      <material name="rotor_cw"/>
    </visual>
  </link>
  <joint name="rotor_2_joint" type="fixed">
    <origin xyz="0.17677669529663687 0.17677669529663687 0.03" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="rotor_2"/>
  </joint>
  <link name="rotor_3">
    <visual>
      <geometry><cylinder radius="0.127" length="0.004"/></geometry>
      <material name="rotor_cw"/>
    </visual>
  </link>
  <joint name="rotor_3_joint" type="fixed">
    <origin xyz="-0.17677669529663687 -0.17677669529663687 0.03" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="rotor_3"/>
  </joint>

  <!-- Arm mount: the DH frame 0 (x0 = -x_B, y0 = -z_B, z0 = -y_B), 5 cm below the body. -->
  <link name="arm_mount">
    <visual>
      <!-- in DH frame 0 axes: from the mount toward the shoulder, up to the body -->
      <origin xyz="0.015 -0.01 0" rpy="0 0 0"/>
      <geometry><box size="0.05 0.02 0.03"/></geometry>
      <material name="arm_steel"/>
    </visual>
  </link>
  <joint name="arm_mount_joint" type="fixed">
    <origin xyz="0 0 -0.05" rpy="-1.5707963267948966 0 3.141592653589793"/>
    <parent link="base_link"/>
    <child link="arm_mount"/>
  </joint>

  <!-- Link 1: shoulder at a0 = 0.03 m along x0 (that is, 3 cm behind the mount). -->
  <link name="link_1">
    <inertial>
      <origin xyz="0 0 -0.0625" rpy="0 0 0"/>
      <mass value="0.1"/>
      <!-- rod l = 0.125 m, r = 0.01 m: m (3 r^2 + l^2) / 12 and m r^2 / 2 -->
      <inertia ixx="1.3270833333e-4" ixy="0" ixz="0" iyy="1.3270833333e-4" iyz="0" izz="5.0e-6"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.0625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.01" length="0.125"/></geometry>
      <material name="arm_orange"/>
    </visual>
  </link>
  <joint name="arm_joint_1" type="revolute">
    <origin xyz="-0.03 0 -0.05" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="link_1"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.5707963268" upper="1.5707963268" effort="1.5" velocity="6.0"/>
  </joint>

  <link name="link_2">
    <inertial>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <mass value="0.1"/>
      <!-- rod l = 0.10 m, r = 0.01 m -->
      <inertia ixx="8.5833333333e-5" ixy="0" ixz="0" iyy="8.5833333333e-5" iyz="0" izz="5.0e-6"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.008" length="0.10"/></geometry>
      <material name="arm_steel"/>
    </visual>
  </link>
  <joint name="arm_joint_2" type="revolute">
    <origin xyz="0 0 -0.125" rpy="0 0 0"/>
    <parent link="link_1"/>
    <child link="link_2"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.3561944902" upper="2.3561944902" effort="1.0" velocity="6.0"/>
  </joint>

  <!-- End effector: the tip of link 2, where a payload attaches. -->
  <link name="ee">
    <visual>
      <geometry><sphere radius="0.012"/></geometry>
      <material name="arm_orange"/>
    </visual>
    <!-- the gripper's pad: what touches a wall or an object (the grip captures from it) -->
    <collision name="tool_tip">
      <geometry><sphere radius="0.012"/></geometry>
    </collision>
  </link>
  <joint name="ee_joint" type="fixed">
    <origin xyz="0 0 -0.10" rpy="0 0 0"/>
    <parent link="link_2"/>
    <child link="ee"/>
  </joint>

  <!-- Rotor models (RotorS convention, read by aerialmanip.model). -->
  <gazebo>
    <plugin name="rotor_0_model" filename="librotors_gazebo_motor_model.so">
      <linkName>rotor_0</linkName><turningDirection>ccw</turningDirection>
      <motorConstant>2.0e-5</motorConstant><momentConstant>0.016</momentConstant>
      <maxRotVelocity>822</maxRotVelocity><motorNumber>0</motorNumber>
    </plugin>
  </gazebo>
  <gazebo>
    <plugin name="rotor_1_model" filename="librotors_gazebo_motor_model.so">
      <linkName>rotor_1</linkName><turningDirection>ccw</turningDirection>
      <motorConstant>2.0e-5</motorConstant><momentConstant>0.016</momentConstant>
      <maxRotVelocity>822</maxRotVelocity><motorNumber>1</motorNumber>
    </plugin>
  </gazebo>
  <gazebo>
    <plugin name="rotor_2_model" filename="librotors_gazebo_motor_model.so">
      <linkName>rotor_2</linkName><turningDirection>cw</turningDirection>
      <motorConstant>2.0e-5</motorConstant><momentConstant>0.016</momentConstant>
      <maxRotVelocity>822</maxRotVelocity><motorNumber>2</motorNumber>
    </plugin>
  </gazebo>
  <gazebo>
    <plugin name="rotor_3_model" filename="librotors_gazebo_motor_model.so">
      <linkName>rotor_3</linkName><turningDirection>cw</turningDirection>
      <motorConstant>2.0e-5</motorConstant><momentConstant>0.016</momentConstant>
      <maxRotVelocity>822</maxRotVelocity><motorNumber>3</motorNumber>
    </plugin>
  </gazebo>
</robot>
