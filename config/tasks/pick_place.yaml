# Second task model (thesis 4.3.3): pick a bottle and place it at a target area. Same machinery as the
# microwave: a sequence of primitives, one subgoal each. The bottle's neck is flat (models/flat_bottle.urdf,
# 80 x 26 mm: the gripper opens 58 mm), so the grasp angle must follow the bottle's yaw: one-episode sweeps at
# [0.7, 0.3, -0.1] grasped with grasp angles within about 0.5 rad of the yaw only (README, chapter 4); with
# the round neck of before and the yaw fixed at 0 every policy succeeded everywhere and no subgoal depended on
# the state. The yaw range is [-1, 1] rad: the fixed mu0 (0) grasps in its middle only.
name: pick_place
scene: pick_place
object: bottle
target: [0.75, 0.45]            # x, y of the target area on the table (m, base frame)
implementation: manip_learning_ros.sequential.pick_place:PickPlaceTask   # the TaskImplementation of its primitives
primitives:
  - {name: reach, subgoal: reach_height, unit: m, mu0: 0.12, sigma: 0.03, bounds: [0.04, 0.25]}
  - {name: grasp, subgoal: grasp_angle, unit: rad, mu0: 0.0, sigma: 0.3, bounds: [-1.5, 1.5]}
  - {name: transport, subgoal: transport_height, unit: m, mu0: 0.10, sigma: 0.03, bounds: [0.03, 0.25]}
  - {name: place, subgoal: place_angle, unit: rad, mu0: 0.0, sigma: 0.3, bounds: [-1.5, 1.5]}
  - {name: withdraw, subgoal: withdraw_height, unit: m, mu0: 0.10, sigma: 0.03, bounds: [0.02, 0.25]}
training:
  position_min: [0.6, 0.2, -0.1]
  position_max: [0.8, 0.4, -0.1]
  position_step: 0.1
  yaw_min: -1.0
  yaw_max: 1.0
  yaw_step: 0.5
costs: {w_T: 10.0, w_c: 0.1}
success: {place_tolerance: 0.05}  # m: bottle within this distance of the target, upright
# Perception with error (task_model.PoseEstimator): every perception is a fresh measurement, the simulator's truth
# displaced by one pose error, std per axis in m and of the yaw in rad (about 1 cm and 2 degrees, as a tabletop
# RGB-D pipeline gives at reference_distance, m, from the camera), shrinking in proportion to the hand camera's
# distance to the bottle (down to min_distance); the estimate filters the measurements of a static scene; {} for the truth
perception: {position_std: 0.01, yaw_std: 0.035, joint_std: 0.0, reference_distance: 0.7, min_distance: 0.1}
