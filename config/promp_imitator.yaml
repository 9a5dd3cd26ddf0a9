# ProMP movement imitation (thesis section 3.4.1).
/**:                               # the promp_imitator node, whatever its name; it loads this file by default
  ros__parameters:
    skill_name: transfer
    demonstrations: ''             # '' = data/transfer_demos/train.json of this package
    model_file: ''                 # '' = $MANIP_LEARNING_HOME/promp/<skill_name>.json (+ <skill_name>.demonstrations/)
    n_basis: 10
    steps: 200
    duration: 6.0                  # s of the imitation trajectory
    condition_variance: 1.0e-6     # Sigma_y* of the new start and target (rad^2)
