# protocol=learn's budget: the one-process layout of `budget=compare` (16 sims x 128 steps per batch, 2,048 frames;
# the agent's epochs and minibatches) with the env's own frame cap (`env.learn.frames`: Gap-env 12M, Corridor-env 30M).
name: learn
frames: ${env.learn.frames}
num_workers: 1
sims_per_worker: 16
steps_per_sim: 128
epochs: null
minibatches: null
eval_episodes: 100
