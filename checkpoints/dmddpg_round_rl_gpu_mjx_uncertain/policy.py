"""Run an exported actor with numpy alone: no JAX, flax, orbax or MuJoCo.

``python -m mjx_assembly.eval.export RUN OUT`` writes, beside the orbax checkpoint,
``OUT/actor.npz`` (the actor's weights), ``OUT/policy.json`` (which observation entries each agent
reads, which action entries it writes, the layers and activations, the env settings the
observation depends on) and a copy of this file as ``OUT/policy.py``, so a deployment needs only
numpy and that folder:

    import sys; sys.path.insert(0, "OUT")
    import policy
    act = policy.load("OUT")        # act(obs[..., S]) -> action[..., 6] in [-1, 1]

Within this repo ``from mjx_assembly.inference import load`` is the same function. This module
imports nothing but numpy and the standard library; keep it that way.
"""

from __future__ import annotations

import json
import os
from typing import Callable

import numpy as np

FORMAT = "mjx-assembly-actor/1"


def _activation(name: str) -> Callable[[np.ndarray], np.ndarray]:
    if name == "relu":
        return lambda x: np.maximum(x, 0.0)
    if name == "tanh":
        return np.tanh
    if name == "identity":
        return lambda x: x
    raise ValueError(f"unknown activation {name!r}")


def load(path: str, seed_index: int = 0) -> Callable[[np.ndarray], np.ndarray]:
    """The deterministic actor ``obs -> action`` of an exported folder (``policy.json`` +
    ``actor.npz``); with a ``--num-seeds`` run, the learner ``seed_index``. ``obs`` is the env's
    observation S, shape ``[S]`` or ``[batch, S]``; the action has 6 entries in [-1, 1]."""
    with open(os.path.join(path, "policy.json")) as f:
        spec = json.load(f)
    if spec.get("format") != FORMAT:
        raise ValueError(f"{path}: policy.json format {spec.get('format')!r}, expected {FORMAT!r}")
    with np.load(os.path.join(path, "actor.npz")) as arrays:
        weights = {k: np.asarray(arrays[k], np.float64) for k in arrays.files}
    num_seeds = int(spec["num_seeds"])
    if not 0 <= seed_index < num_seeds:
        raise ValueError(f"{path}: seed_index {seed_index} out of range ({num_seeds} seed(s))")
    if num_seeds > 1:  # the stored arrays carry a leading seed axis
        weights = {k: v[seed_index] for k, v in weights.items()}
    layers = [(weights[f"{name}/kernel"], weights[f"{name}/bias"], _activation(act))
              for name, act in zip(spec["layers"], spec["activations"])]
    agents = [(np.asarray(a["obs_indices"], np.int64), np.asarray(a["action_indices"], np.int64))
              for a in spec["agents"]]
    obs_size, action_size = int(spec["observation"]["size"]), int(spec["action_size"])
    input_width = layers[0][0].shape[-2]

    def act(obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, np.float64)
        if obs.shape[-1] != obs_size:
            raise ValueError(f"observation has {obs.shape[-1]} entries, the actor reads {obs_size}")
        action = np.zeros(obs.shape[:-1] + (action_size,))
        for i, (obs_ix, act_ix) in enumerate(agents):
            # Agents with fewer observation entries than the widest see zeros in the rest, as in
            # training (agents.algorithms.agent_obs pads and masks).
            x = np.zeros(obs.shape[:-1] + (input_width,))
            x[..., :len(obs_ix)] = obs[..., obs_ix]
            for kernel, bias, fn in layers:
                x = fn(x @ kernel[i] + bias[i])
            action[..., act_ix] = x
        return action.astype(np.float32)

    return act
