# Markerless hand-tracker ingest (thesis section 2.3.1).
hand_tracker_ingest:
  ros__parameters:
    setup_file: ''                 # '' = data/demonstrations/kinect_extrinsics.yaml of this package
    rate: 30.0
    smoothing_window: 5
    max_gap: 0.2
    split_gap: 1.0
    min_duration: 1.0
    task: ''
    end_of_demo_timeout: 1.0
