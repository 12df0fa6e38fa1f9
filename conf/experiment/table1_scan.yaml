# @package _global_
# Table I with the paper's scan-block network under the learning settings (docs/training.md "Corridor-env"): the
# paper's protocol (spawn within 8 m of the goal, the tolerance ADR 0.5 -> 0.05 m with one decision per 32,768
# frames) with `agent=ppo_fast agent.net=paper`, entropy coefficient 5e-4 and each action held for 4 simulator
# steps (`env.action_repeat=4`, beyond the paper); both rewards x 3 seeds, each run evaluated from the paper's spawn
# at the Table I tolerances, 100 episodes per cell.
#   python -m wbc.run +experiment=table1_scan [hydra/launcher=joblib hydra.launcher.n_jobs=2 budget.learner_threads=1]
#   python experiments/tables.py table1 experiments/results/table1_scan --label '{reward} (scan net)'
defaults:
  - override /env: corridor
  - override /agent: ppo_fast
  - override /adr: tolerance
  - override /budget: compare

agent:
  net: paper
  entropy_coef: 5.0e-4
env:
  action_repeat: 4
adr:
  update_every: 16
budget:
  frames: 30000000        # an upper bound per run (the paper: 60M); resume=auto continues a stopped sweep
  eval_episodes: 100
resume: auto
logger:
  wandb: false
evaluation:
  envs: [corridor]
  tolerances: [0.5, 0.2, 0.1, 0.07]

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      reward: baseline,clamp
      seed: 0,1,2
  sweep:
    dir: experiments/results/table1_scan
    subdir: ${reward.name}-s${seed}
