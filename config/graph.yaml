# The manip_learning_ros node graph: every node that `ros2 launch manip_learning_ros pipeline.launch.py`
# and `make demo` start, with its parameter file(s) from this folder. `simulation: true` marks the nodes
# that stand in for the real robot (left out with use_sim:=false / --no-sim).
nodes:
  - {name: baxter_sim, executable: baxter_sim, parameters: [baxter_sim.yaml], simulation: true}
  - {name: hand_tracker_ingest, executable: hand_tracker_ingest, parameters: [hand_tracker_ingest.yaml]}
  - {name: segmenter_dmp_learner, executable: segmenter_dmp_learner, parameters: [segmenter_dmp_learner.yaml]}
  - {name: promp_imitator, executable: promp_imitator, parameters: [promp_imitator.yaml]}
  - {name: mpc_adapter, executable: mpc_adapter, parameters: [mpc_adapter.yaml]}
  - {name: coactive_feedback, executable: coactive_feedback, parameters: [coactive_feedback.yaml]}
  - {name: subgoal_learner, executable: subgoal_learner, parameters: [subgoal_learner.yaml]}
  - {name: sequential_planner, executable: sequential_planner, parameters: [sequential_planner.yaml]}
