# @package _global_
# The paper's discount.
agent:
  gamma: 0.999
