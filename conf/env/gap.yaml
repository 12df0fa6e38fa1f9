# Gap-env-train (SPEC §5.4): a 0.35 m x 1.0 m tunnel, reachable only with the arm straight and aligned.
name: gap
id: wbc/Gap-v0
timeout_s: 120.0
prob_new_layout: 0.25
prob_proceed: 0.0
obs_noise: true
action_noise: true
lidar: {noise: true, backend: analytic}
scene: {}                 # generator overrides (wbc.sim.scenes.GapParams fields)
paper: {frames: 30000000, sims: 16}   # the seed's Gap-env budget (SPEC §7.3)
learn: {frames: 12000000}              # protocol=learn's frame cap (budget=learn): the two stages took 6.1-10.6M
