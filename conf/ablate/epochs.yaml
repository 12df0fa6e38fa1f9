# @package _global_
# The paper's 30 epochs per batch (the minibatch count stays the preset's 4).
agent:
  epochs: 30
