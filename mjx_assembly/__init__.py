"""mjx-assembly: multi-agent deep RL for BA006N shaft-hole assembly in MuJoCo MJX."""

from mjx_assembly.config import ConfigError, EnvConfig, experiment_config
from mjx_assembly.env import AssemblyEnv, State, make_env

__all__ = ["AssemblyEnv", "ConfigError", "EnvConfig", "State", "experiment_config", "make_env"]
__version__ = "0.1.0"
