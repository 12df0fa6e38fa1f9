# Shows learning on 2 CPU cores in under an hour (measured: ~535 frames/s with 2 workers, so ~37 min alone; two
# runs side by side with num_workers=1 each took ~45 min, see experiments/results/). The paper's 30 epochs x 8
# minibatches per batch would make the learner (~0.26 ms per sample per forward+backward here) take ~20x longer than
# collecting; this budget uses 4 epochs of 4 minibatches on batches of 16 sims x 128 steps (2048 frames) instead.
name: laptop
frames: 1200000
num_workers: 2
sims_per_worker: 8
steps_per_sim: 128
epochs: 4
minibatches: 4
eval_episodes: 50          # per tolerance and env in the after-training evaluation
