# Segmentation and DMP learning of hand skills (thesis sections 2.3.2-2.3.4).
/**:                               # the segmenter_dmp_learner node, whatever its name; it loads this file by default
  ros__parameters:
    skill_library: ''              # '' = $MANIP_LEARNING_HOME/skills (default ~/.ros/manip_learning_ros/skills)
    motion_weight: 0.5
    n_basis: 30
    trajectory_rate: 10.0
    # segmentation (manip_learning_ros/demonstration/segmentation.py)
    smoothing: 5
    prominence: 0.02
    depth: 0.6                     # extrema of s(t): a valley this part of the way down, a peak this part of its height
    noise_prominence: 4.0          # extrema of s(t): prominence in sqrt(s) at least this many x the velocity noise
    min_extent: 0.2                # Algorithm 1: each part spans at least this fraction of the split segment's extent
    gap_smoothing: 3               # frames, the smallest; widened with the noise estimated from the data
    gap_prominence: 0.15           # of the demonstration's own finger-gap range
    event_fraction: 0.5            # one-dwell grasp / release: closing slowed to / opening reached this of its peak speed
    departure_fraction: 0.02       # carried: grasp where the palm leaves the dwell, above this of its p95 speed
    arrival_fraction: 0.01         # carried: release where the palm reaches the dwell, below this of its p95 speed
    rest_factor: 8.0               # carried: + this many times the palm speed's noise (both levels)
    rest_speed: 0.015              # carried: both levels at least this palm speed (m/s), above a holding hand's drift
    dwell_window: 17
    dwell_speed: 0.15
    event_window: 0.6
    min_segment_time: 0.2
    n_candidates: 3
    split_repetitions: true        # one skill version per back-to-back grasp-hold-release cycle
    # gripper
    object_width: 0.0              # m; the gripper closes to this width at the learned grasp
    hand_gap_range: [0.0, 0.0]     # [closed, open] finger gap (m); [0, 0] = each demonstration's own range
