# @package _global_
# Kindle et al.'s spawn-distance ADR (their "post paper" reference commit, SPEC §6): the robot spawns within
# `scene.spawn_range_x_m` of the goal along the corridor, a range that grows by the success-rate rule from 2 m to
# the paper's 8 m; the tolerance ADR starts once it has reached 8 m (`adr.after`). Corridor-env only.
curriculum:
  terms:
    spawn_distance:
      param: scene.spawn_range_x_m
      kind: levels
      start: 2.0
      end: 8.0
      steps: 10
      advance_at: 0.63
      retreat_at: 0.10
      window: 5
      update_every: 16      # one decision per 32,768 frames at 2,048-frame batches (the reference's cadence)
adr:
  after: spawn_distance
