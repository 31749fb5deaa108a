"""The policies an evaluation runs: a trained actor restored from a run directory, the scripted
expert, or the expert with its force-guided search."""

from __future__ import annotations

import dataclasses
import json
import os
import sys
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from mjx_assembly.agents.algorithms import layout_for_env, make_model
from mjx_assembly.configs import ConfigError
from mjx_assembly.env.assembly import make_env
from mjx_assembly.env.expert import make_expert
from mjx_assembly.env.search import SearchConfig, make_search
from mjx_assembly.eval.config import EvalError
from mjx_assembly.eval.rollout import ActorPolicy, Policy
from mjx_assembly.names import display_name
from mjx_assembly.train.checkpoint import CheckpointError, checkpoint_steps, one_line, restore_actor
from mjx_assembly.train.config import TrainConfig, run_identity


@dataclasses.dataclass(frozen=True)
class LoadedRun:
    """A trained policy restored from a run directory (actor parameters only)."""

    run_dir: str
    """The run directory (holds config.json and checkpoints/)."""

    label: str
    """Row/legend label: the paper's name of the run's algorithm, or the directory name."""

    train_config: Any
    """The run's ``TrainConfig``."""

    step: int
    """Checkpoint step (chunks run) the parameters come from."""

    actor_params: Any
    """Actor parameters; with several seeds a leading seed axis."""

    actor: str
    """Which actor they are: "online", or "average" (the slow average of a run trained with
    ``actor_average_rate > 0``, or an export of one)."""

    num_seeds: int
    """Seeds trained side by side in the run (1 for a plain run)."""

    model: Any
    """``agents.algorithms.Model`` of the run (its ``policy(params, obs)`` is the deterministic actor)."""

    def policy(self, seed_index: int = 0) -> Policy:
        """The deterministic actor of one seed: ``a = π(o)``, no exploration noise."""
        params = self.actor_params
        if self.num_seeds > 1:
            params = jax.tree.map(lambda x: x[seed_index], params)
        return ActorPolicy(self.model.policy, jax.tree.map(jnp.asarray, params))


def run_label(config_json: dict | None, run_dir: str) -> str:
    """The paper's name for a run's algorithm (config.json), else the directory's name."""
    algo, _ = run_identity((config_json or {}).get("config") or {})
    if algo:
        return display_name(str(algo))
    return os.path.basename(os.path.normpath(run_dir))


def read_run_config(run_dir: str) -> dict:
    """``run_dir/config.json`` as written by train.py (``{"preset", "config"}``)."""
    path = os.path.join(run_dir, "config.json")
    if not os.path.isdir(run_dir):
        raise EvalError(f"checkpoint {run_dir!r}: no such run directory")
    if not os.path.exists(path):
        raise EvalError(f"checkpoint {run_dir!r}: no config.json (not a train.py run directory)")
    try:
        with open(path) as f:
            data = json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        raise EvalError(f"checkpoint {run_dir!r}: unreadable config.json ({e})") from None
    if not isinstance(data, dict) or not isinstance(data.get("config"), dict):
        raise EvalError(f"checkpoint {run_dir!r}: config.json has no 'config' object")
    return data


def load_run(run_dir: str, step: int | None = None, env=None,
             warn: Callable[[str], None] | None = None) -> LoadedRun:
    """Restore the actor of a train.py run (``run_dir/checkpoints``) for evaluation on CPU.

    Only the evaluated actor's parameters are read (``checkpoint.restore_actor``): the online ones,
    or the slow average of a run trained with ``actor_average_rate > 0`` (an exported policy holds
    the one it was exported with as its only actor). Raises
    :class:`EvalError` (one line) for a missing or incompatible checkpoint.

    The parameters are checked against the checksums saved with them and for NaN / inf. Without
    ``step``, a latest step that fails is reported through ``warn`` (one line) and the newest one
    that passes is used. A ``step`` asked for by number must be intact, but may hold non-finite
    parameters (with a warning): evaluating it shows what such an actor does (``nan_action``).
    """
    warn = warn or (lambda text: print(f"warning: {text}", file=sys.stderr))
    data = read_run_config(run_dir)
    try:
        train_config = TrainConfig.from_dict(data["config"])
    except (ConfigError, TypeError, ValueError) as e:
        raise EvalError(f"checkpoint {run_dir!r}: config.json does not match this version's "
                        f"TrainConfig ({one_line(e)})") from None
    ckpt_dir = os.path.join(os.path.abspath(run_dir), "checkpoints")
    if not os.path.isdir(ckpt_dir):
        raise EvalError(f"checkpoint {run_dir!r}: no checkpoints/ directory")
    env = env or make_env(train_config.env)
    model = make_model(train_config.agent, layout_for_env(train_config.agent.algo, env), env.obs_size,
                       env.action_size)
    num_seeds = train_config.num_seeds
    steps = checkpoint_steps(ckpt_dir)
    if not steps:
        raise EvalError(f"checkpoint {run_dir!r}: checkpoints/ holds no checkpoint")
    if step is not None and step not in steps:
        raise EvalError(f"checkpoint {run_dir!r}: no step {step} (has {steps})")
    abstract = jax.eval_shape(model.init, jax.random.PRNGKey(0)).actor.params
    if num_seeds > 1:
        abstract = jax.tree.map(lambda x: jax.ShapeDtypeStruct((num_seeds,) + x.shape, x.dtype),
                                abstract)
    # An export holds one actor, the one it was exported with; before averages, always the online.
    exported = data.get("exported_from")
    averaged = train_config.actor_average_rate > 0 and exported is None
    actor = (exported.get("actor", "online") if isinstance(exported, dict)
             else "average" if averaged else "online")
    candidates = [step] if step is not None else sorted(steps, reverse=True)
    for i, s in enumerate(candidates):
        try:
            params = restore_actor(ckpt_dir, s, abstract, allow_nonfinite=step is not None, warn=warn,
                                   average=averaged)
            step = s
            break
        except CheckpointError as e:
            if step is not None:
                raise EvalError(f"checkpoint {run_dir!r}: {e}") from None
            later = (f"using step {candidates[i + 1]} instead" if i + 1 < len(candidates)
                     else "no older step")
            warn(f"checkpoint {run_dir!r}: {e}; {later}")
    else:
        raise EvalError(f"checkpoint {run_dir!r}: no intact checkpoint (steps "
                        f"{', '.join(map(str, candidates))} all failed)")
    # Orbax restores a partial tree without checking shapes against the target: check here, so a
    # checkpoint of another observation layout fails clearly instead of inside the first matmul.
    want = [tuple(x.shape) for x in jax.tree.leaves(abstract)]
    got = [tuple(np.shape(x)) for x in jax.tree.leaves(params)]
    if jax.tree.structure(abstract) != jax.tree.structure(params) or want != got:
        diff = next(((g, w) for g, w in zip(got, want) if g != w), (len(got), len(want)))
        raise EvalError(f"checkpoint {run_dir!r} step {step}: actor does not match the run's config "
                        f"(saved {diff[0]} vs expected {diff[1]}; was config.json edited?)")
    return LoadedRun(run_dir=run_dir, label=run_label(data, run_dir), train_config=train_config,
                     step=int(step), actor_params=params, actor=actor, num_seeds=num_seeds, model=model)


def expert_policy(env) -> Policy:
    """The scripted expert (deterministic Cartesian servo, ``env.expert``)."""
    return make_expert(env)


def search_policy(env, config: SearchConfig | None = None) -> Policy:
    """The scripted expert with a force-guided search at the hole (``env.search``)."""
    return make_search(env, config)
