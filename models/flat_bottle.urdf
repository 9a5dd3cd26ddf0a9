<?xml version="1.0"?>
<!-- Graspable bottle with a flat neck (a flask): round 44 mm body, neck 80 x 26 mm (wider than the 58 mm opening of
     the Baxter electric gripper along its x axis, graspable only across its 26 mm side, y): a top grasp must close
     its fingers along the bottle's y axis, within about 0.5 rad. Origin: centre of the bottom. -->
<robot name="flat_bottle">
  <link name="bottle">
    <inertial>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <mass value="0.3"/>
      <inertia ixx="0.0006763" ixy="0" ixz="0" iyy="0.0006763" iyz="0" izz="7.26e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.022" length="0.16"/></geometry>
      <material name="green"><color rgba="0.1 0.6 0.2 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0.08" rpy="0 0 0"/>
      <geometry><cylinder radius="0.022" length="0.16"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0.185" rpy="0 0 0"/>
      <geometry><box size="0.08 0.026 0.05"/></geometry>
      <material name="green"><color rgba="0.1 0.6 0.2 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0.185" rpy="0 0 0"/>
      <geometry><box size="0.08 0.026 0.05"/></geometry>
    </collision>
  </link>
</robot>
