<?xml version="1.0"?>
<!-- Duck-like fragile object from spheres (about 11 x 9 x 13 cm). Origin: bottom of the body sphere. -->
<robot name="duck">
  <link name="duck">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0002"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
      <material name="yellow"><color rgba="0.95 0.85 0.1 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0.045" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.03 0 0.1" rpy="0 0 0"/>
      <geometry><sphere radius="0.028"/></geometry>
      <material name="yellow"><color rgba="0.95 0.85 0.1 1"/></material>
    </visual>
    <collision>
      <origin xyz="0.03 0 0.1" rpy="0 0 0"/>
      <geometry><sphere radius="0.028"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.065 0 0.095" rpy="0 0 0"/>
      <geometry><box size="0.03 0.02 0.008"/></geometry>
      <material name="orange"><color rgba="1 0.5 0 1"/></material>
    </visual>
    <collision>
      <origin xyz="0.065 0 0.095" rpy="0 0 0"/>
      <geometry><box size="0.03 0.02 0.008"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.045 0 0.06" rpy="0 0 0"/>
      <geometry><sphere radius="0.018"/></geometry>
      <material name="yellow"><color rgba="0.95 0.85 0.1 1"/></material>
    </visual>
    <collision>
      <origin xyz="-0.045 0 0.06" rpy="0 0 0"/>
      <geometry><sphere radius="0.018"/></geometry>
    </collision>
  </link>
</robot>
