# MPC movement adaptation (thesis section 3.4.2).
/**:                               # the mpc_adapter node, whatever its name; it loads this file by default
  ros__parameters:
    horizon: 11                    # T_p
    max_obstacles: 3               # objects (weight slots of the reward)
    max_spheres: 12                # their spheres together (the NLP's slots): 3 objects of baxter_sim's 4-sphere covers
    perception_std: 0.0            # m per axis of the perceived obstacle centres; spheres grown by 2.5 x it
    compiled: true                 # C code of the NLP compiled once with gcc, cached
    cache_dir: ''                  # '' = $MANIP_LEARNING_HOME/casadi_cache
