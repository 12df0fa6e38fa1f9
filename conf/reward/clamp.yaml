# Seed paper, Eq. 1 with the appendix weights (SPEC §4.2): joints clamped at their limits (SPEC §4.4), no
# joint-limit penalty or termination, no safety-margin term. A term is a positive magnitude; its weight carries the
# sign; a null weight switches the term off.
name: clamp
joint_limit_mode: clamp        # clamp | terminate
clamp_mode: clip_cmd           # clip_cmd (SPEC §4.4 proposal) | pybullet_only (reference: stop at the limit, keep wind-up)
clamp_eps_rad: 0.01
self_collision_floor: false    # beyond the paper: true also clamps q4 above the arm's self-collision boundary for the
                               # current q1, so the arm cannot fold onto its rack (clip_cmd only; docs/world.md)
hold_time_s: 1.0               # T_h, seed table (the reference code used 1.5, SPEC §9 item 1)
hold_distance_shape: linear    # linear: 1 - min(1, d_g/d_h) (paper) | quadratic: (1 - d_g/d_h)^2 (code)
safety_threshold_m: 0.3        # d_th, only read by the safety_margin term
path_progress: polyline        # d_pt: polyline (reference: path left from the nearest segment) | geodesic (obstacle-aware
                               # distance to the goal; potential-based, no detour exploit; docs/training.md)
weights:
  time: -15.0                  # w_t, per step tau / T_t
  path_deviation: -10.0        # w_pd, per step increase of the distance to the HPF path
  path_progress: 50.0          # w_pt, per step decrease of the remaining path length / d_pt,init
  hold_time: 20.0              # w_ht, per in-tolerance step tau / T_h
  hold_distance: 40.0          # w_hd, per in-tolerance step shape(d_g/d_h) tau / T_h
  hold_refund: -1.0            # -I_h: the accumulated hold reward, taken back when the EE leaves the tolerance
  collision: -60.0             # D_c, terminates
  success: 10.0                # D_h, terminates after T_h of uninterrupted holding
  joint_limit: null            # D_jl (baseline only)
  safety_margin: null          # w_sm (baseline only)
