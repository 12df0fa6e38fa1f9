# @package _global_
# The paper's GAE lambda.
agent:
  gae_lambda: 0.8
