# Subgoal learning by practice (thesis sections 4.3.2-4.3.3, Algorithm 3).
/**:                               # the subgoal_learner node, whatever its name; it loads this file by default
  ros__parameters:
    task: microwave                # config/tasks/<task>.yaml
    policy_file: ''                # '' = $MANIP_LEARNING_HOME/subgoal_policies/<task>.json (stored as <task>.v<k>.json)
    iterations: 2                  # the full 625-state grid took 28 min with 2 (README); the shipped policy used 3 (stride 2)
    samples: 10                    # K episodes per iteration
    temperature: 1.0               # lambda, eq. 4.10
    workers: 2
    kernel_bandwidth: 0.0          # eq. 4.12 features: linear in the handle pose (> 0: kernels this many grid spacings wide)
    explained_only: true           # regress only the subgoals the state explains, the others constant (the shipped recipe)
