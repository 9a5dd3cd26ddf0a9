# Segmentation and DMP learning of hand skills (thesis sections 2.3.2-2.3.4).
segmenter_dmp_learner:
  ros__parameters:
    skill_library: ''              # '' = $MANIP_LEARNING_HOME/skills (default ~/.ros/manip_learning_ros/skills)
    motion_weight: 0.5
    n_basis: 30
    trajectory_rate: 10.0
