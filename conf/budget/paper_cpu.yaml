# The paper's frame and sim counts (SPEC §7.3: Gap-env 30M frames with 16 sims, Corridor-env 60M with 32) with the
# learner split measured best on this 2-core CPU (issue 9, experiments/results/benchmarks.md): 128 steps per sim
# per batch and 4 epochs of 4 minibatches instead of 2,048 steps and 30 x 8. Per 32,768 frames that is 256 Adam
# steps of 512 samples against the paper's 240 of 4,096 (4 vs 30 sample-gradients per frame; docs/training.md).
# One process steps all sims (one core; the second core stays free for other work), so pair it with
# adr.update_every=16 for the paper's ADR cadence (one decision per 32,768 frames at 16 sims), as
# `+experiment=paper_protocol_gap` does.
name: paper_cpu
frames: ${env.paper.frames}
num_workers: 1
sims_per_worker: ${env.paper.sims}
steps_per_sim: 128
epochs: 4
minibatches: 4
eval_episodes: 100
learner_threads: 1         # one core while learning; 2 also takes the second core (benchmarks.md has the speeds)
