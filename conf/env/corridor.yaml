# Corridor-env (SPEC §5.1): corridor with doors, random shelves, two bookcases; continuous mode after a success.
name: corridor
id: wbc/Corridor-v0
timeout_s: 120.0
prob_new_layout: 0.25
prob_proceed: 0.25
obs_noise: true
action_noise: true
lidar: {noise: true, backend: analytic}
scene: {}                 # generator overrides (wbc.sim.scenes.CorridorParams fields)
paper: {frames: 60000000, sims: 32}   # the seed's Corridor-env budget (SPEC §7.3)
learn: {frames: 30000000}              # protocol=learn's frame cap (budget=learn): an upper bound
