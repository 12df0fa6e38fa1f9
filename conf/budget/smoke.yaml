# A run that exercises every piece in well under 2 minutes on one core.
name: smoke
frames: 2048
num_workers: 1            # collector processes; 1 = the collector runs in the trainer's process
sims_per_worker: 4        # sims stepped as one batched env per worker
steps_per_sim: 128        # rollout length per sim per PPO iteration (the reference's n_steps)
epochs: 2                 # overrides agent.epochs (null = keep the agent's)
minibatches: 2            # overrides agent.minibatches
eval_episodes: 4          # per tolerance and env in the after-training evaluation
