# Pick a bottle and place it elsewhere on the table, a cube beside it.
name: pick_place
floor_z: -0.93
table: {surface_z: -0.1, x_min: 0.35, x_max: 1.05, y_left: 0.75, y_right: -0.45, thickness: 0.04}
objects:
  - {name: bottle, model: flat_bottle.urdf, role: graspable, position: [0.70, 0.30], yaw: 0.0}
  - {name: cube, model: cube.urdf, role: graspable, position: [0.60, 0.05], yaw: 0.0}
noise: {position_std: 0.0, yaw_std: 0.0}
