# Kindle et al. reward as the seed trained it (SPEC §4.1): everything in clamp.yaml plus the joint-limit penalty and
# termination and the LIDAR safety-margin penalty (the seed appendix's starred weights).
defaults:
  - clamp
  - _self_

name: baseline
joint_limit_mode: terminate    # a joint within 1e-3 rad of a limit ends the episode with D_jl
weights:
  joint_limit: -20.0           # D_jl
  safety_margin: -1.0          # w_sm, per step tau * (1 - d_sm/d_th) * |v_base,xy| while d_sm <= d_th
