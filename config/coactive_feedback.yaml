# Coactive reward learning from operator feedback (thesis section 3.4.3, Algorithm 2).
/**:                               # the coactive_feedback node, whatever its name; it loads this file by default
  ros__parameters:
    weights_dir: ''                # '' = $MANIP_LEARNING_HOME/coactive (<object type>.v<k>.json, the newest 3 kept)
    max_obstacles: 3
