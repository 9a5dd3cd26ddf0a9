# Chapter 4 task model "open the microwave" (thesis 4.4): a sequence of primitives with one subgoal each.
# mu0: initial subgoal mean (thesis: -0.1, 0.8, 0); sigma: exploration std of N(mu_g, Sigma_g) (diagonal);
# bounds: physical range of the subgoal (samples are clipped to it).
# pull_angle is measured in the robot's frame (the opened door's plane ends at yaw -g2 in the base frame; the
# door angle is g2 + yaw, microwave.py "Subgoal frames"): in the microwave's frame (the thesis' wording) the
# same door angles (near 0.7 rad) succeeded at every pose swept and a constant subgoal did as well as a learned
# one; in the robot's frame the best g2 moves with the yaw, so it has to be learned per state. mu0 of g2 is the
# thesis' 0.8 as a door angle at the training range's central yaw (-0.25): 0.8 + 0.25 = 1.05.
# The yaw range is the thesis' width and step (1 rad, 0.25) turned by -0.25 rad: one-episode sweeps of g2 at
# [0.8, 0.2, 0] (g1 -0.06, g3 0) succeeded for g2 1.2-1.4 at yaw -0.75, 0.9-1.4 at -0.5, 0.7-1.2 at -0.25 and
# 0.4-1.0 at 0, so in the thesis' [-0.5, 0.5] one constant near 0.95 sat in every window (the constant
# mean of the tuned subgoals did as well as the learned policy); with -0.75 no constant does. The arm reaches
# the turned range better: feasible stride-2 states 18/27/27/21/12 of 27 at yaw -0.75/-0.5/-0.25/0/0.25, 7 at
# 0.5 (README, chapter 4). Sigma_g is the thesis' "known independent standard covariance", read as the
# exploration width the subgoals' success windows allow: one-episode sweeps of one subgoal (the others at a
# successful sample) at 4 training states succeeded over spans of 0.14-0.18 m of grasp height (0.02 m steps;
# the lower edge 0-0.04 m below mu0), 0.3-0.4 rad of g2 (0.1 rad steps) and 0-0.2 rad of pitch (0.1 steps):
# sigma is a quarter of the narrowest window with half a step either side for g2 and the pitch, and half the
# margin below mu0 for the grasp height. Episodes sampled around those successful subgoals
# succeeded in 5 of 40 with the sigmas before (0.04, 0.35, 0.2), in 69 of 120 with these (0.02, 0.12, 0.05);
# over 80 each, 39 with the grasp height's 0.04, 49 with a pitch sigma of 0.1, 37 with a g2 sigma of 0.2
# (README, chapter 4). With the sigmas before, eq. 4.10's weights rested on one or two successes per
# iteration and the mean did not improve. The bounds hold the useful door angles (0.4-1.1 rad) at every yaw.
name: microwave
scene: microwave
object: microwave
implementation: manip_learning_ros.sequential.microwave:MicrowaveTask   # the TaskImplementation of its primitives
primitives:
  - {name: reach_grasp, subgoal: grasp_z_offset, unit: m, mu0: -0.1, sigma: 0.02, bounds: [-0.16, 0.16]}
  - {name: pull_open, subgoal: pull_angle, unit: rad, mu0: 1.05, sigma: 0.12, bounds: [0.0, 1.8]}
  - {name: insert_push, subgoal: insert_pitch, unit: rad, mu0: 0.0, sigma: 0.05, bounds: [-0.9, 0.9]}
# training states: microwave position grid and yaw grid (thesis: 5 cm, 0.25 rad -> 625 states; yaw turned, above)
training:
  position_min: [0.7, 0.1, -0.1]
  position_max: [0.9, 0.3, 0.1]
  position_step: 0.05
  yaw_min: -0.75
  yaw_max: 0.25
  yaw_step: 0.25
costs: {w_T: 10.0, w_c: 0.1}   # eqs. 4.7-4.8: a failure (10) outweighs any path (~1-3)
success: {door_open: 1.45}       # rad: "fully open" (door limit 1.9)
# Perception with error (task_model.PoseEstimator): every perception is a fresh measurement, the simulator's truth
# displaced by one pose error, std per axis in m and of the yaw in rad (about 1 cm and 2 degrees, as a tabletop
# RGB-D pipeline gives at reference_distance, m, from the camera), the door angle by joint_std; the deviations shrink
# in proportion to the hand camera's distance to the handle (down to min_distance) and the estimate filters the
# measurements of a static scene; {} for the truth
perception: {position_std: 0.01, yaw_std: 0.035, joint_std: 0.035, reference_distance: 0.7, min_distance: 0.1}
