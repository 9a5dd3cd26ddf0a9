<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>manip_learning_ros</name>
  <version>0.1.0</version>
  <description>Baxter learns manipulation skills from markerless demonstrations and practice: DMP segmentation,
    ProMP imitation, MPC adaptation with coactive reward learning, subgoal learning and sequential planning.</description>
  <maintainer email="maintainers@manip-learning-ros.org">manip_learning_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <depend>rclpy</depend>
  <depend>manip_learning_msgs</depend>
  <depend>std_msgs</depend>
  <depend>std_srvs</depend>
  <depend>sensor_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>trajectory_msgs</depend>
  <depend>visualization_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>rosgraph_msgs</depend>
  <depend>unique_identifier_msgs</depend>
  <depend>action_msgs</depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- The algorithms' Python dependencies (versions pinned in requirements.txt). rosdep resolves the keys
       below; where no rosdep key exists the comment names the pip package to install
       (pip install -r requirements.txt installs all of them). -->
  <exec_depend>python3-pybullet-pip</exec_depend>  <!-- pip: pybullet (simulator, collision checker) -->
  <exec_depend>pinocchio</exec_depend>             <!-- ros-jazzy-pinocchio; pip: pin (kinematics) -->
  <!-- casadi: no rosdep key; pip: casadi (the MPC's NLP; gcc compiles it at first start) -->
  <!-- example-robot-data: no rosdep key; pip: example-robot-data (the Baxter URDF and meshes) -->
  <!-- mcap, mcap-ros2-support: no rosdep key; pip (replaying and recording MCAP sessions) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
