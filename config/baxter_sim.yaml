# PyBullet Baxter (stands in for the robot's joint interface).
/**:                               # the baxter_sim node, whatever its name; it loads this file by default
  ros__parameters:
    scene: table_bowl              # a file of config/scenes/ (name or path); reset/switch with ~/reset_scene
    gui: false                     # true: open the pybullet window
    seed: 0
    physics_rate: 300.0            # Hz of sim time (a multiple of publish_rate)
    publish_rate: 100.0            # /robot/joint_states, Hz of sim time
    command_timeout: 0.2           # s without JointCommand before a limb holds
    real_time_factor: 1.0          # 0: as fast as possible
    task_context_rate: 10.0
    perception_position_std: 0.0   # noise of the perceived object poses (m)
    perception_yaw_std: 0.0        # (rad)
    obstacle_margin: 0.005         # m added to the obstacle spheres d_k (the MPC keeps the fingers' body spheres out)
    obstacle_cover_spheres: 4      # each obstacle object as this many spheres fitted to its shape, all with its name
                                   # (3 objects of 4: mpc_adapter's max_spheres 12)
