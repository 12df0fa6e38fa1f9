from wbc.envs.config import ENV_IDS
from wbc.envs.registration import register_all

register_all()

__all__ = ["ENV_IDS", "register_all"]
