# About an hour on 2 CPU cores. Measured (experiments/results/README.md): two Gap-env runs side by side, one core
# each (num_workers=1, sims_per_worker=16), took 51-53 min for 1.2M frames (~425 frames/s each). The paper's 30
# epochs x 8 minibatches per batch would make the learner (~0.17 ms per sample per forward+backward+step here) take
# ~20x longer than collecting; this budget uses 4 epochs of 4 minibatches on batches of 16 sims x 128 steps
# (2,048 frames) instead. Alone on the machine the 2 x 8 layout ran at ~557 frames/s (Gap-env, measured
# 2026-12-12); `make table1|table2 budget=laptop` runs two 1 x 16 jobs side by side instead (~880 frames/s together).
# Re-measured 2026-12-15 (experiments/results/benchmarks.md, session 6, machine otherwise idle, Gap-env, paper
# network, bf16 learner on both cores): 2 x 8 x 128 -> 1,755 frames/s (collect 0.47 s, learn 0.65 s per 2,048-frame
# batch; the code before issue 9: 905); 2 x 16 x 128 with 8 minibatches (same minibatch size and Adam steps per
# frame) -> 2,182, but it halves the policy updates per frame, which changes what is learned; the split stays 2 x 8.
# Session 7 (fused scan kernel and the plain-tensor actor in the collector, same conditions): 2 x 8 x 128 -> 2,269
# frames/s (collect 0.34 s, learn 0.54 s).
name: laptop
frames: 1200000
num_workers: 2
sims_per_worker: 8
steps_per_sim: 128
epochs: 4
minibatches: 4
eval_episodes: 50          # per tolerance and env in the after-training evaluation
# The collector's two workers wait while a synchronous PPO update runs, so the learner takes both cores (measured
# 2026-12-15, Gap-env, paper network, bf16, machine otherwise idle: learn 0.85 -> 0.74 s per batch, 1,570 -> 1,736
# frames/s end to end). Set 1 when two runs share the machine (`make table1|table2` runs two jobs side by side).
learner_threads: 2
