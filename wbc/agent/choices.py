"""The network options `wbc.agent.models.make_actor_critic` builds, named without importing torch: `wbc.config.check`
validates a config against them before anything heavy is imported, so a bad value is reported in a second or two."""

NETS = ("paper", "mlp")  # agent.net: the scan-block network (SPEC §7.1) | separate policy and value MLPs
OBS_NORMS = ("box", "running")  # agent.obs_norm: fixed Box bounds | running mean and std
INITS = ("default", "orthogonal")  # agent.init: PyTorch's | orthogonal (SB3 / CleanRL)
