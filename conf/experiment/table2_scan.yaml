# @package _global_
# Table II's paper-network row under the learning protocol (issue 24 item 1): the one-run Gap-env protocol
# (conf/protocol_env/learn_gap.yaml: 0.5 m until `take_off`, then the tolerance ADR at lr 5e-5, entropy 5e-4, KL target 0.003) with the
# paper's scan-block network at the update that keeps it stable on Corridor-env (4 epochs, lr 1e-4 in stage 1;
# docs/training.md "Corridor-env needs the scan-block network"); both rewards x 3 seeds, evaluated at 0.05 m on
# Gap-env-train and Gap-env-test (200 episodes each).
#   python -m wbc.run +experiment=table2_scan [hydra/launcher=joblib hydra.launcher.n_jobs=2 budget.learner_threads=1]
#   one job: python -m wbc.run +experiment=table2_scan reward=clamp seed=0 hydra.mode=RUN \
#     hydra.run.dir=experiments/results/table2_scan/clamp-s0
#   python experiments/tables.py table2 experiments/results/table2_scan --label '{reward} (learn, scan net)' \
#     --name table2_scan
defaults:
  - override /env: gap
  - override /protocol: learn

agent:
  net: paper
  epochs: 4
  lr: 1.0e-4
budget:
  eval_episodes: 200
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
    dir: experiments/results/table2_scan
    subdir: ${reward.name}-s${seed}
