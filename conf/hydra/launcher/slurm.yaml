# SLURM through hydra-submitit-launcher, sized for the paper budget: one job per sweep point with 33 CPUs (32 sim
# workers for Corridor-env, 16 for Gap-env, plus the learner) and 48 h; checkpoints make a requeued job resume
# (the experiments set resume=auto). Pick the partition on the command line: hydra.launcher.partition=<name>.
defaults:
  - submitit_slurm

timeout_min: 2880
cpus_per_task: 33
mem_gb: 64
nodes: 1
tasks_per_node: 1
gpus_per_node: 0
max_num_timeout: 3
