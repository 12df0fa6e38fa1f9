# One training run: `python -m wbc.run reward=clamp env=gap`; pick one option per group on the command line.
defaults:
  - schema                # structured-config schema (wbc/config.py): a typo or a wrong type fails at composition
  - env: gap              # corridor | gap | gap_test
  - reward: clamp         # clamp (the paper's method) | baseline (Kindle et al.)
  - adr: tolerance        # tolerance (the SPEC §6 curriculum) | fixed (a constant tolerance)
  - start: none           # none (the env's spawn, the paper) | reverse (start-state curriculum from scripted episodes)
  - curriculum: none      # none | spawn_distance (Kindle's spawn-distance ADR before the tolerance ADR); any env parameter
  - pretrain: none        # none | scripted (imitate the scripted controller before PPO; beyond the paper)
  - agent: ppo            # ppo (the paper's, scan-block network) | ppo_fast (the learning preset; protocol=learn)
  - budget: laptop        # smoke (< 2 min) | laptop (~1 h on 2 cores) | compare (protocol=learn) | paper (60M / 30M)
  - logger: wandb         # wandb (offline) | csv; metrics.csv is always written
  - _self_                # this file's values, before the protocol's (which may set `evaluation`)
  - protocol: learn       # learn (what learns on a laptop: the groups above as conf/protocol/learn.yaml and
                          # conf/protocol_env/learn_<env>.yaml set them) | paper (the groups above as chosen here)
  - optional protocol_env: ${protocol}_${env}

seed: 0
device: auto              # learner device: auto (cuda if available) | cpu | cuda; sims always run on the CPU
run_name: ${env.name}-${reward.name}-s${seed}
resume: null              # a run directory to continue from checkpoints/latest.pt; auto: this run dir if it has one
fork: null                # start from another run's checkpoint (run dir or .pt; same env, reward, network) with this
                          # run's other settings, frames counted on from it (e.g. switch the ADR on after learning)
checkpoint_every: 10      # PPO iterations between numbered checkpoints; latest.pt is rewritten every iteration
checkpoint_keep: 20       # newest numbered checkpoints kept (older ones are deleted); 0 keeps them all
progress: true            # tqdm progress bar on stderr
evaluation:               # after training, latest.pt is evaluated on each env listed here (the experiments set it)
  envs: []                # e.g. [gap, gap_test]; writes <run_dir>/eval-<env>.json
  tolerances: [0.5, 0.2, 0.1, 0.07]
  seed: 100000            # episode k resets with seed + k
  workers: 2
torch_threads: 1          # intra-op threads of the learner (and in-process policy); >1 oversubscribes 2 cores

hydra:
  job:
    chdir: false
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${run_name}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.override_dirname}
