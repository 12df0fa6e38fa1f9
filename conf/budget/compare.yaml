# The layout of the Stable-Baselines3 comparison (issue 12): one process stepping 16 sims, 128 steps per sim per
# batch (2,048 frames), the agent's own epochs and minibatches (ppo_fast: 10 x 4 of 512), 3M frames.
name: compare
frames: 3000000
num_workers: 1
sims_per_worker: 16
steps_per_sim: 128
epochs: null
minibatches: null
eval_episodes: 100
