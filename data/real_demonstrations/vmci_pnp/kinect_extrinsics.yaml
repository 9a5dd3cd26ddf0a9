# Set-up of the imported vMCI pick-and-place sessions (written by scripts/import_vmci_pnp.py).
extrinsics:
  parent_frame: base
  child_frame: kinect_rgb_optical_frame
  translation: [0.15, 0.0, 0.65]
  rotation: [0.62721137512625, -0.62721137512625, 0.3265055756219769, -0.3265055756219769]
body_frame:
  demonstrator_centre: [1.45, 0.0, 0.05]
  robot_centre: [-0.05, 0.35, -0.35]
  mapping: mirror_facing
