# The seed's budgets (SPEC §7.3): Corridor-env 60M frames with 32 sims, Gap-env 30M with 16; 2048 steps per sim per
# update, the agent's 30 epochs x 8 minibatches. For a cluster node: one sim per worker process.
name: paper
frames: ${env.paper.frames}
num_workers: ${env.paper.sims}
sims_per_worker: 1
steps_per_sim: 2048
epochs: null
minibatches: null
eval_episodes: 100          # per tolerance and env in the after-training evaluation
