"""The Hydra config tree, shipped inside the installed package as `wbc.conf` (pyproject.toml maps this folder there),
so `python -m wbc.run`, `wbc.evaluate` and `gym.make("wbc/...")` find it from a wheel as from this checkout."""
