# @package _global_
# Table I under the learning protocol on Corridor-env (`protocol=learn`, conf/protocol_env/learn_corridor.yaml;
# docs/training.md "Corridor-env needs the scan-block network"): the paper's spawn and tolerance ADR 0.5 -> 0.05 m
# (one decision per 32,768 frames) with `agent=ppo_fast agent.net=paper`, entropy coefficient 5e-4 and each action
# held for 4 simulator steps (`env.action_repeat=4`, beyond the paper); both rewards x 3 seeds, each run evaluated
# from the paper's spawn at the Table I tolerances, 100 episodes per cell.
#   python -m wbc.run +experiment=table1_scan [hydra/launcher=joblib hydra.launcher.n_jobs=2 budget.learner_threads=1]
#   python experiments/tables.py table1 experiments/results/table1_scan --label '{reward} (scan net)'
defaults:
  - override /env: corridor
  - override /protocol: learn
  - override /budget: compare   # the layout of budget=learn; the name and cap these runs were started with

budget:
  frames: 30000000
agent:             # the preset's update, as these runs were started (protocol=learn now takes 4 epochs at lr 1e-4)
  epochs: 10
  lr: 2.5e-4

resume: auto
logger:
  wandb: false

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      reward: baseline,clamp
      seed: 0,1,2
  sweep:
    dir: experiments/results/table1_scan
    subdir: ${reward.name}-s${seed}
