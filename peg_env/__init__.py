"""pih's simulation core: the `PegInHole-v0` Gymnasium environment on MuJoCo contact physics.

Importing this package registers `PegInHole-v0`, so both `gym.make("PegInHole-v0")` (after
`import peg_env` or `gym.register_envs(peg_env)`) and `gym.make("peg_env:PegInHole-v0")` work.
"""

from gymnasium.envs.registration import register, registry

from .config import ConfigError, PegInHoleConfig, build_config

ENV_ID = "PegInHole-v0"

if ENV_ID not in registry:
    register(id=ENV_ID, entry_point="peg_env.env:PegInHoleEnv", disable_env_checker=False)

__all__ = ["ENV_ID", "ConfigError", "PegInHoleConfig", "build_config"]
__version__ = "0.1.0"
