# Set-up of the synthetic demonstrations: T_base_camera of the Kinect (translation, quaternion
# x y z w) and the body frame of Sec. 2.3.1 (robot base frame, m). Read with
# manip_learning_ros.demonstration.tracker_sessions.read_setup_yaml.
extrinsics:
  parent_frame: base
  child_frame: kinect_rgb_optical_frame
  translation: [0.15, 0.0, 0.65]
  rotation: [0.62721137512625, -0.62721137512625, 0.3265055756219769, -0.3265055756219769]
body_frame:
  demonstrator_centre: [1.45, 0.0, 0.05]
  robot_centre: [0.0, 0.0, 0.0]
  mapping: mirror_facing
