# @package _global_
# PyTorch's default initialisation (the paper's) in place of the orthogonal one.
agent:
  init: default
