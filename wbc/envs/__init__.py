from wbc.envs.registration import ENV_IDS, register_all

register_all()

__all__ = ["ENV_IDS", "register_all"]
