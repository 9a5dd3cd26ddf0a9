<?xml version="1.0"?>
<!-- Graspable knife: handle (11 x 2.2 x 3 cm) centred at the origin, blade along +x. Origin: handle centre on the bottom face. -->
<robot name="knife">
  <link name="knife">
    <inertial>
      <origin xyz="0.03 0 0.014" rpy="0 0 0"/>
      <mass value="0.15"/>
      <inertia ixx="1.73e-05" ixy="0" ixz="0" iyy="0.00072" iyz="0" izz="0.00072"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><box size="0.11 0.022 0.03"/></geometry>
      <material name="black"><color rgba="0.1 0.1 0.1 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><box size="0.11 0.022 0.03"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.12 0 0.0125" rpy="0 0 0"/>
      <geometry><box size="0.13 0.003 0.025"/></geometry>
      <material name="steel"><color rgba="0.75 0.75 0.8 1"/></material>
    </visual>
    <collision>
      <origin xyz="0.12 0 0.0125" rpy="0 0 0"/>
      <geometry><box size="0.13 0.003 0.025"/></geometry>
    </collision>
  </link>
</robot>
