# Chapter 4: open the microwave. Its pose (origin: centre of the bottom face, front towards -x at yaw 0)
# is a scene parameter; the thesis varies it in [(0.7,0.1,-0.1),(0.9,0.3,0.1)] m and yaw in [-0.5,0.5] rad.
# The microwave is a fixed body (it stays where it is put, also above the table top for z > -0.1).
name: microwave
floor_z: -0.93
table: {surface_z: -0.1, x_min: 0.55, x_max: 1.25, y_left: 0.75, y_right: -0.45, thickness: 0.04}
objects:
  - name: microwave
    model: microwave.urdf
    role: articulated
    position: [0.8, 0.2, -0.1]
    yaw: 0.0
    fixed: true
    grasp_link: handle
    attach: point
    joint_friction: 0.3
noise: {position_std: 0.0, yaw_std: 0.0}
