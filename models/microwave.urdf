<?xml version="1.0"?>
<!-- Articulated microwave for the chapter 4 opening task (manip_learning_ros).
     Frame of microwave_body: origin at the centre of the bottom face, +x into the oven (the front faces -x,
     i.e. the robot at yaw 0). Outer size 0.32 (depth) x 0.46 (width) x 0.28 (height) m; a control panel
     block takes the -y 12 cm of the front, the cavity is behind the door.
     door_hinge: vertical axis on the front +y edge. Its axis is -z so that a positive angle swings the
     free (handle) edge towards the robot: 0 = closed, 1.9 rad = fully open (past perpendicular).
     handle: vertical bar (radius 1 cm, 24 cm long) on the door's free edge, 4.5 cm in front of the door,
     held by two stand-offs at its ends; the handle frame is the bar centre. -->
<robot name="microwave">
  <material name="mw_grey"><color rgba="0.75 0.75 0.78 1"/></material>
  <material name="mw_dark"><color rgba="0.15 0.15 0.18 1"/></material>
  <material name="mw_glass"><color rgba="0.2 0.25 0.3 0.9"/></material>
  <link name="microwave_body">
    <inertial>
      <origin xyz="0 0 0.14" rpy="0 0 0"/>
      <mass value="12.0"/>
      <inertia ixx="0.29" ixy="0" ixz="0" iyy="0.18" iyz="0" izz="0.31"/>
    </inertial>
    <visual><origin xyz="0 0 0.01" rpy="0 0 0"/><geometry><box size="0.32 0.46 0.02"/></geometry><material name="mw_grey"/></visual>
    <collision><origin xyz="0 0 0.01" rpy="0 0 0"/><geometry><box size="0.32 0.46 0.02"/></geometry></collision>
    <visual><origin xyz="0 0 0.27" rpy="0 0 0"/><geometry><box size="0.32 0.46 0.02"/></geometry><material name="mw_grey"/></visual>
    <collision><origin xyz="0 0 0.27" rpy="0 0 0"/><geometry><box size="0.32 0.46 0.02"/></geometry></collision>
    <visual><origin xyz="0.15 0 0.14" rpy="0 0 0"/><geometry><box size="0.02 0.46 0.24"/></geometry><material name="mw_grey"/></visual>
    <collision><origin xyz="0.15 0 0.14" rpy="0 0 0"/><geometry><box size="0.02 0.46 0.24"/></geometry></collision>
    <visual><origin xyz="-0.01 0.22 0.14" rpy="0 0 0"/><geometry><box size="0.30 0.02 0.24"/></geometry><material name="mw_grey"/></visual>
    <collision><origin xyz="-0.01 0.22 0.14" rpy="0 0 0"/><geometry><box size="0.30 0.02 0.24"/></geometry></collision>
    <visual><origin xyz="-0.01 -0.17 0.14" rpy="0 0 0"/><geometry><box size="0.30 0.12 0.24"/></geometry><material name="mw_dark"/></visual>
    <collision><origin xyz="-0.01 -0.17 0.14" rpy="0 0 0"/><geometry><box size="0.30 0.12 0.24"/></geometry></collision>
  </link>
  <link name="door">
    <inertial>
      <origin xyz="-0.011 -0.17 0.14" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.016" ixy="0" ixz="0" iyy="0.0065" iyz="0" izz="0.0097"/>
    </inertial>
    <visual><origin xyz="-0.011 -0.17 0.14" rpy="0 0 0"/><geometry><box size="0.02 0.34 0.27"/></geometry><material name="mw_glass"/></visual>
    <collision><origin xyz="-0.011 -0.17 0.14" rpy="0 0 0"/><geometry><box size="0.02 0.34 0.27"/></geometry></collision>
  </link>
  <joint name="door_hinge" type="revolute">
    <origin xyz="-0.16 0.23 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <parent link="microwave_body"/>
    <child link="door"/>
    <limit lower="0.0" upper="1.9" effort="20.0" velocity="3.0"/>
    <dynamics damping="0.2" friction="0.0"/>
  </joint>
  <link name="handle">
    <inertial>
      <origin xyz="0.02 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="5e-4" ixy="0" ixz="0" iyy="5e-4" iyz="0" izz="1e-5"/>
    </inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.01" length="0.24"/></geometry><material name="mw_dark"/></visual>
    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.01" length="0.24"/></geometry></collision>
    <visual><origin xyz="0.0225 0 0.113" rpy="0 0 0"/><geometry><box size="0.045 0.016 0.014"/></geometry><material name="mw_dark"/></visual>
    <collision><origin xyz="0.0225 0 0.113" rpy="0 0 0"/><geometry><box size="0.045 0.016 0.014"/></geometry></collision>
    <visual><origin xyz="0.0225 0 -0.113" rpy="0 0 0"/><geometry><box size="0.045 0.016 0.014"/></geometry><material name="mw_dark"/></visual>
    <collision><origin xyz="0.0225 0 -0.113" rpy="0 0 0"/><geometry><box size="0.045 0.016 0.014"/></geometry></collision>
  </link>
  <joint name="handle_fixed" type="fixed">
    <origin xyz="-0.066 -0.31 0.14" rpy="0 0 0"/>
    <parent link="door"/>
    <child link="handle"/>
  </joint>
</robot>
