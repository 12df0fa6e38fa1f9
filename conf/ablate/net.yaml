# @package _global_
# The paper's scan-block network (SPEC §7.1) in place of the separate 64 x 64 MLPs.
agent:
  net: paper
