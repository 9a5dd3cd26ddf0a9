# Chapter 3: move a knife on the table while staying away from a fragile duck.
name: knife_fragile
floor_z: -0.93
table: {surface_z: -0.1, x_min: 0.35, x_max: 1.05, y_left: 0.75, y_right: -0.45, thickness: 0.04}
objects:
  - {name: knife, model: knife.urdf, role: graspable, position: [0.65, 0.45], yaw: 0.0}
  - {name: duck, model: duck.urdf, role: obstacle, position: [0.72, 0.15], yaw: 3.14159, fixed: false}
noise: {position_std: 0.0, yaw_std: 0.0}
