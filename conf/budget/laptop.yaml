# About an hour on 2 CPU cores: 1.2M frames of 2 worker processes x 8 sims x 128 steps (2,048-frame batches),
# 4 epochs x 4 minibatches per batch (the paper's 30 x 8 would make the learner ~20x slower than collecting at this
# batch size; docs/training.md "Budgets"). Measured speeds: experiments/results/benchmarks.md.
name: laptop
frames: 1200000
num_workers: 2
sims_per_worker: 8
steps_per_sim: 128
epochs: 4
minibatches: 4
eval_episodes: 50          # per tolerance and env in the after-training evaluation
# intra-op threads of the synchronous PPO update: the collector's workers wait meanwhile, so it takes both cores;
# set 1 when two runs share the machine (`make table1|table2` runs two jobs side by side)
learner_threads: 2
