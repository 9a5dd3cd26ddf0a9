<?xml version="1.0"?>
<!-- Bowl obstacle from primitives: disc bottom and a ring of 16 wall boxes (outer radius about 8 cm, 6 cm tall). Origin: centre of the bottom. -->
<robot name="bowl">
  <link name="bowl">
    <inertial>
      <origin xyz="0 0 0.025" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.001125" ixy="0" ixz="0" iyy="0.001125" iyz="0" izz="0.00225"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.005" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.01"/></geometry>
      <material name="blue"><color rgba="0.2 0.3 0.8 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0.005" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.01"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.075 0 0.03" rpy="0 0 0"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
      <material name="blue"><color rgba="0.2 0.3 0.8 1"/></material>
    </visual>
    <collision>
      <origin xyz="0.075 0 0.03" rpy="0 0 0"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.069291 0.028701 0.03" rpy="0 0 0.3927"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
      <material name="blue"><color rgba="0.2 0.3 0.8 1"/></material>
    </visual>
    <collision>
      <origin xyz="0.069291 0.028701 0.03" rpy="0 0 0.3927"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.053033 0.053033 0.03" rpy="0 0 0.7854"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
      <material name="blue"><color rgba="0.2 0.3 0.8 1"/></material>
    </visual>
    <collision>
      <origin xyz="0.053033 0.053033 0.03" rpy="0 0 0.7854"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.028701 0.069291 0.03" rpy="0 0 1.1781"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
      <material name="blue"><color rgba="0.2 0.3 0.8 1"/></material>
    </visual>
    <collision>
      <origin xyz="0.028701 0.069291 0.03" rpy="0 0 1.1781"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
    </collision>
    <visual>
      <origin xyz="4.5924e-18 0.075 0.03" rpy="0 0 1.5708"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
      <material name="blue"><color rgba="0.2 0.3 0.8 1"/></material>
    </visual>
    <collision>
      <origin xyz="4.5924e-18 0.075 0.03" rpy="0 0 1.5708"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.028701 0.069291 0.03" rpy="0 0 1.9635"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
      <material name="blue"><color rgba="0.2 0.3 0.8 1"/></material>
    </visual>
    <collision>
      <origin xyz="-0.028701 0.069291 0.03" rpy="0 0 1.9635"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.053033 0.053033 0.03" rpy="0 0 2.3562"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
      <material name="blue"><color rgba="0.2 0.3 0.8 1"/></material>
    </visual>
    <collision>
      <origin xyz="-0.053033 0.053033 0.03" rpy="0 0 2.3562"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.069291 0.028701 0.03" rpy="0 0 2.7489"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
      <material name="blue"><color rgba="0.2 0.3 0.8 1"/></material>
    </visual>
    <collision>
      <origin xyz="-0.069291 0.028701 0.03" rpy="0 0 2.7489"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.075 9.1849e-18 0.03" rpy="0 0 3.1416"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
      <material name="blue"><color rgba="0.2 0.3 0.8 1"/></material>
    </visual>
    <collision>
      <origin xyz="-0.075 9.1849e-18 0.03" rpy="0 0 3.1416"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.069291 -0.028701 0.03" rpy="0 0 3.5343"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
      <material name="blue"><color rgba="0.2 0.3 0.8 1"/></material>
    </visual>
    <collision>
      <origin xyz="-0.069291 -0.028701 0.03" rpy="0 0 3.5343"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.053033 -0.053033 0.03" rpy="0 0 3.927"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
      <material name="blue"><color rgba="0.2 0.3 0.8 1"/></material>
    </visual>
    <collision>
      <origin xyz="-0.053033 -0.053033 0.03" rpy="0 0 3.927"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
    </collision>
    <visual>
      <origin xyz="-0.028701 -0.069291 0.03" rpy="0 0 4.3197"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
      <material name="blue"><color rgba="0.2 0.3 0.8 1"/></material>
    </visual>
    <collision>
      <origin xyz="-0.028701 -0.069291 0.03" rpy="0 0 4.3197"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
    </collision>
    <visual>
      <origin xyz="-1.3777e-17 -0.075 0.03" rpy="0 0 4.7124"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
      <material name="blue"><color rgba="0.2 0.3 0.8 1"/></material>
    </visual>
    <collision>
      <origin xyz="-1.3777e-17 -0.075 0.03" rpy="0 0 4.7124"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.028701 -0.069291 0.03" rpy="0 0 5.1051"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
      <material name="blue"><color rgba="0.2 0.3 0.8 1"/></material>
    </visual>
    <collision>
      <origin xyz="0.028701 -0.069291 0.03" rpy="0 0 5.1051"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.053033 -0.053033 0.03" rpy="0 0 5.4978"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
      <material name="blue"><color rgba="0.2 0.3 0.8 1"/></material>
    </visual>
    <collision>
      <origin xyz="0.053033 -0.053033 0.03" rpy="0 0 5.4978"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
    </collision>
    <visual>
      <origin xyz="0.069291 -0.028701 0.03" rpy="0 0 5.8905"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
      <material name="blue"><color rgba="0.2 0.3 0.8 1"/></material>
    </visual>
    <collision>
      <origin xyz="0.069291 -0.028701 0.03" rpy="0 0 5.8905"/>
      <geometry><box size="0.008 0.033837 0.06"/></geometry>
    </collision>
  </link>
</robot>
