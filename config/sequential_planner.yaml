# Sequential planning on the spatiotemporal roadmap with re-planning (thesis section 4.3.4, Algorithm 4).
/**:                               # the sequential_planner node, whatever its name; it loads this file by default
  ros__parameters:
    task: microwave
    update_period: 0.5             # s between perception updates / re-plans
    subgoal_samples: 10            # per primitive (thesis 4.4.2)
    seed: 0
