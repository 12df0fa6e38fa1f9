# @package _global_
# The paper's observation scaling: fixed bounds of the observation box, no running mean / std.
agent:
  obs_norm: box
