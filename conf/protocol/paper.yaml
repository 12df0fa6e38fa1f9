# @package _global_
# The paper's protocol: its agent (`agent=ppo`, the scan-block network at the paper's hyper-parameters), the
# tolerance ADR from the first frame, at the size the `budget` group picks (laptop by default; `budget=paper` for the
# paper's 60M / 30M frames). Nothing here: the other groups' defaults are the paper's. Experiments that assemble
# their own settings start from it (`override /protocol: paper`).
