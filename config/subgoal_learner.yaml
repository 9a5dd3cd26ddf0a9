# Subgoal learning by practice (thesis sections 4.3.2-4.3.3, Algorithm 3).
/**:                               # the subgoal_learner node, whatever its name; it loads this file by default
  ros__parameters:
    task: microwave                # config/tasks/<task>.yaml
    policy_file: ''                # '' = $MANIP_LEARNING_HOME/subgoal_policies/<task>.json (stored as <task>.v<k>.json)
    iterations: 2                  # a third changed nothing measurable (README)
    samples: 10                    # K episodes per iteration
    temperature: 1.0               # lambda, eq. 4.10
    workers: 2
    kernel_bandwidth: 0.5          # eq. 4.12 features: kernels 0.5 grid spacings wide (0: linear)
