# colcon stops crawling at the root package, so name both packages of this repository explicitly.
# (In a workspace: colcon build --base-paths src/manip_learning_ros/msg_defs src/manip_learning_ros)
build:
  base-paths: [msg_defs, .]
list:
  base-paths: [msg_defs, .]
test:
  base-paths: [msg_defs, .]
