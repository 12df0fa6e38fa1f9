# @package _global_
# The paper's rewards as they are: no division by the running std of the discounted return.
agent:
  reward_norm: none
