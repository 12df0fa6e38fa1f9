# wandb, offline: runs land in <run_dir>/wandb/offline-run-*; `wandb sync <that dir>` uploads them later.
wandb: true
project: wbc
group: null               # sweeps set this so their runs line up in one dashboard
tags: []
