# PPO from a randomly initialised network (the paper).
enabled: false
