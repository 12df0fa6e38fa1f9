# Imitate the scripted controller before PPO (wbc/demos.py; beyond the paper): record `episodes` of it once per
# run (run_dir/demos.npz), fit the actor to its solved episodes and the critic to every episode's returns.
enabled: true
episodes: 192             # reset seeds seed .. seed + episodes - 1
seed: 600000
tolerance_m: null         # the tolerance of the recorded episodes; null: the ADR's start (adr.tolerance_start_m)
epochs: 20                # passes over the demonstrations
minibatch: 1024
lr: 1.0e-3
dagger_rounds: 0          # DAgger rounds: the pretrained policy drives, the controller labels every step
dagger_episodes: 64       # episodes per round (reset seeds seed + 10000 * round ..)
dagger_expert_prob: 0.0   # probability that the controller's action is executed instead of the policy's
