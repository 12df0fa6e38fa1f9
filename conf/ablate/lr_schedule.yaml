# @package _global_
# The paper's piecewise-linear learning rate (2.5e-4 -> 2e-4 over 80 % of the run's frames) in place of a constant
# 2.5e-4.
agent:
  lr_schedule: piecewise
