# @package _global_
# What learns on a 2-core laptop (docs/training.md "Protocols"): the learning preset `agent=ppo_fast`, in the
# one-process layout of `budget=compare` (16 sims x 128 steps per batch) up to the env's frame cap (`budget=learn`),
# plus the env's own part (conf/protocol_env/learn_<env>.yaml). `protocol=paper` is the paper's agent and budget.
defaults:
  - override /agent: ppo_fast
  - override /budget: learn
