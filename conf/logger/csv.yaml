# metrics.csv only (it is always written); no wandb.
wandb: false
project: wbc
group: null
tags: []
