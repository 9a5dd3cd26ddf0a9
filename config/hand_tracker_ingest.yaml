# Markerless hand-tracker ingest (thesis section 2.3.1).
/**:                               # the hand_tracker_ingest node, whatever its name; it loads this file by default
  ros__parameters:
    setup_file: ''                 # '' = kinect_extrinsics.yaml beside a replayed recording, else data/demonstrations/
    rate: 30.0
    smoothing_window: 5
    max_gap: 0.2                   # palm dropouts longer than this reject a demonstration (s)
    max_finger_gap: 0.6            # fingertips hidden up to this long are bridged from the hand geometry (s)
    split_gap: 1.0
    min_duration: 1.0
    rest_split: 0.0                # 0 = off; else split recordings without demo indices at rests this long (s)
    workspace_min: [-0.1, -0.5, -0.5]   # robot-frame box of Baxter's left-arm reach; outside: a warning (m)
    workspace_max: [0.9, 1.1, 0.6]
    task: ''
    end_of_demo_timeout: 1.0
    max_demo_frames: 36000         # a live demonstration is ended after this many frames (bounded buffer)
