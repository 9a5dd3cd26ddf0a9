<?xml version="1.0"?>
<!-- Graspable 4 cm cube (manip_learning_ros). Origin: centre of the bottom face. -->
<robot name="cube">
  <link name="cube">
    <inertial>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="2.66667e-05" ixy="0" ixz="0" iyy="2.66667e-05" iyz="0" izz="2.66667e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.04"/></geometry>
      <material name="red"><color rgba="0.8 0.1 0.1 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><box size="0.04 0.04 0.04"/></geometry>
    </collision>
  </link>
</robot>
