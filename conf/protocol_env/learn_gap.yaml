# @package _global_
# Gap-env under `protocol=learn`: the two stages that reach 0.05 m (docs/training.md "To 0.05 m") as one run. Stage 1
# learns at the fixed start tolerance (0.5 m) with the preset's lr and entropy coefficient; once 90 % of the sims'
# last 5 episodes succeed (decided every 16 iterations, 32,768 frames), `take_off` fires for good: the tolerance ADR
# starts (one decision per 32,768 frames, the reference's cadence) with lr 5e-5, entropy coefficient 5e-4 and the
# KL-adaptive lr at a target of 0.003 (the lr then stays within 1-100 % of 5e-5; docs/training.md "Protocols").
# `curriculum/take_off` in metrics.csv is 0 before and 1 after; `lr` and `entropy_coef` are logged per iteration.
curriculum:
  terms:
    take_off:
      kind: trigger
      advance_at: 0.9
      window: 5
      update_every: 16
      set:
        agent.lr: 5.0e-5
        agent.entropy_coef: 5.0e-4
        agent.desired_kl: 0.003
adr:
  after: take_off
  update_every: 16
evaluation:
  envs: [gap, gap_test]   # Table II's cells
  tolerances: [0.05]
