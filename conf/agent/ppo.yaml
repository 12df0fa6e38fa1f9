# PPO as the seed ran it (SPEC §7.2; stable-baselines PPO2 semantics where TorchRL leaves a choice).
name: ppo
lr: 2.5e-4                # start of the piecewise-linear schedule
lr_end: 2.0e-4            # reached at lr_decay_end_fraction of training, constant after
lr_schedule: piecewise    # piecewise (reference) | constant
lr_hold_fraction: 0.005   # lr stays at `lr` for the first 0.5 % of training
lr_decay_end_fraction: 0.8
desired_kl: null          # KL-adaptive lr (beyond the paper): a target approximate KL per update; null: off
clip_epsilon: 0.2
proximal_policy: behaviour  # behaviour (PPO: clip against the collecting policy) | update_start (beyond the paper:
                            # clip against the policy as the update begins, for budget.prefetch=true's stale batches)
max_proximal_weight: null   # update_start: cap on each sample's weight pi_proximal / pi_behaviour; null: none
clip_value: false         # the reference's cliprange_vf = -1
gamma: 0.999
gae_lambda: 0.8
entropy_coef: 0.003760312514286235
critic_coef: 0.5
max_grad_norm: 0.5
adam_eps: 1.0e-5
epochs: 30
minibatches: 8
normalize_advantage: true # per minibatch
recompute_gae_each_epoch: false   # SB2 computes advantages once per batch
