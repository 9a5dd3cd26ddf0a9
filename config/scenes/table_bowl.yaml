# Chapter 3: table top (surface 10 cm below the Baxter base frame) with a bowl obstacle and a cube.
name: table_bowl
floor_z: -0.93
table: {surface_z: -0.1, x_min: 0.35, x_max: 1.05, y_left: 0.75, y_right: -0.45, thickness: 0.04}
objects:
  - {name: bowl, model: bowl.urdf, role: obstacle, position: [0.70, 0.25], yaw: 0.0, fixed: true}
  - {name: cube, model: cube.urdf, role: graspable, position: [0.65, 0.50], yaw: 0.0}
noise: {position_std: 0.0, yaw_std: 0.0}
