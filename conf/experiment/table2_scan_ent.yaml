# @package _global_
# Table II's paper-network row with the stage-1 entropy coefficient at 5e-4 (the value of stage 2 and of the
# Corridor-env scan-network pilots) instead of the paper's 0.00376: `+experiment=table2_scan` otherwise. With 0.00376
# the scan-block network's entropy stayed at 7.1-7.6 nats and no episode succeeded in 2.65M frames
# (table2_scan/clamp-s0); with 5e-4 seed 0 found the insertion at 2.84M frames and took off at 3.02M
# (table2_scan_ent/clamp-s0, first trained as `+experiment=table2_scan agent.entropy_coef=5e-4`, the same config).
# docs/training.md "Which settings matter" has the runs.
#   python -m wbc.run +experiment=table2_scan_ent [hydra/launcher=joblib hydra.launcher.n_jobs=2 budget.learner_threads=1]
#   one job: python -m wbc.run +experiment=table2_scan_ent reward=clamp seed=1 hydra.mode=RUN \
#     hydra.run.dir=experiments/results/table2_scan_ent/clamp-s1
#   python experiments/tables.py table2 experiments/results/table2_scan_ent --label '{reward} (learn, scan net)' \
#     --name table2_scan_ent
defaults:
  - table2_scan
  - override /protocol: learn
  - _self_

agent:
  entropy_coef: 5.0e-4

hydra:
  sweep:
    dir: experiments/results/table2_scan_ent
