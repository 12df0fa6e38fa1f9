# @package _global_
# The learning preset as it is (`agent=ppo_fast`): the ablation table's reference row. Each other option of this
# group moves one of the preset's settings back to the paper's value (conf/agent/ppo.yaml, SPEC §7.2) and nothing
# else; `+experiment=ablation` sweeps them (docs/training.md "Which settings matter").
