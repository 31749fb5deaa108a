"""mjx-assembly: multi-agent deep RL for BA006N shaft-hole assembly in MuJoCo MJX.

The package's parts, each a folder that imports only the ones listed before it:

- ``env/``: the task (config, kinematics, scene, rewards, the env, the scripted expert);
- ``agents/``: the learner's pure parts (state types, networks, replay, the one DDPG-family update);
- ``train/``: running a training (run config and presets, the trainer, devices, checkpoints,
  run directories, logs);
- ``eval/``: the paper's tests of a policy (rollout, statistics, tables, writers, policy loading,
  export);
- ``viz/``: plots, videos and the viewer;
- ``commands/``: train.py's and eval.py's command lines, which may use any part.

Top-level modules (``names``, ``configs``, ``cli_fields``, ``console``, ``inference``, ``_quiet``)
import nothing of the package. Importing ``mjx_assembly`` loads none of its parts: the names below
are looked up on first use, so ``import mjx_assembly`` stays free of MuJoCo and JAX.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_EXPORTS = {
    "AssemblyEnv": "mjx_assembly.env.assembly",
    "State": "mjx_assembly.env.assembly",
    "make_env": "mjx_assembly.env.assembly",
    "ConfigError": "mjx_assembly.configs",
    "EnvConfig": "mjx_assembly.env.config",
    "experiment_config": "mjx_assembly.env.config",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name]), name)
        globals()[name] = value  # looked up once
        return value
    raise AttributeError(f"module 'mjx_assembly' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
