cmake_minimum_required(VERSION 3.8)
project(manip_learning_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/HandTrackerFrame.msg"
  "msg/Demonstration.msg"
  "msg/DmpSegment.msg"
  "msg/SkillModel.msg"
  "msg/TrajectoryWithVariance.msg"
  "msg/ObstacleSphere.msg"
  "msg/TaskContext.msg"
  "msg/RewardWeights.msg"
  "msg/SubgoalPolicy.msg"
  "msg/PrimitiveSpec.msg"
  "msg/SequentialTaskSpec.msg"
  "msg/JointCommand.msg"
  "msg/GripperCommand.msg"
  "msg/GripperState.msg"
  "msg/ContactEvent.msg"
  "msg/ContactEvents.msg"
  "msg/AdaptedTrajectory.msg"
  "srv/GenerateMovement.srv"
  "srv/ImitateMovement.srv"
  "srv/AdaptMovement.srv"
  "srv/SubmitFeedback.srv"
  "srv/LearnSubgoals.srv"
  "srv/PlanSequence.srv"
  "srv/ResetScene.srv"
  "srv/SetObjectPose.srv"
  "srv/ReplaySession.srv"
  "action/ExecuteJointTrajectory.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs trajectory_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
