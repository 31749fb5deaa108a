"""Orbax checkpoints of the whole learner state, plus the run's config as JSON.

A checkpoint holds everything in ``LearnerState`` (online and target parameters, optimizer states,
replay buffer, env states, RNG, counters), so a restored run continues bit-for-bit where it
stopped. The step number of a checkpoint is the number of chunks run. Restoring needs the target
structure, which is ``jax.eval_shape(init, key)``: nothing is computed or compiled for it.
"""

from __future__ import annotations

import os
from typing import Any

import jax
import jax.numpy as jnp
import orbax.checkpoint as ocp

from mjx_assembly.types import LearnerState


class Checkpointer:
    """Save every ``every`` chunks into ``directory``, keeping the newest ``keep``."""

    def __init__(self, directory: str, every: int, keep: int):
        self.every = every
        self.manager = ocp.CheckpointManager(
            os.path.abspath(directory),
            options=ocp.CheckpointManagerOptions(max_to_keep=keep, create=True),
        )

    def latest_step(self) -> int | None:
        return self.manager.latest_step()

    def all_steps(self) -> list[int]:
        return list(self.manager.all_steps())

    def should_save(self, chunk: int) -> bool:
        return chunk % self.every == 0

    def save(self, chunk: int, state: LearnerState, config: dict, meta: dict | None = None,
             force: bool = False) -> bool:
        """Save ``state`` as step ``chunk`` (asynchronous; ``wait`` or ``close`` to finish)."""
        if not (force or self.should_save(chunk)) or chunk in self.all_steps():
            return False
        args = ocp.args.Composite(state=ocp.args.StandardSave(_strip_empty(state)),
                                  config=ocp.args.JsonSave(config),
                                  meta=ocp.args.JsonSave(meta or {}))
        return bool(self.manager.save(chunk, args=args, force=True))

    def restore(self, abstract_state: Any, step: int | None = None) -> tuple[LearnerState, dict, dict]:
        """(state, config dict, meta dict) of checkpoint ``step`` (default: the latest)."""
        step = self.latest_step() if step is None else step
        if step is None:
            raise FileNotFoundError("no checkpoint to restore")
        abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, abstract_state)
        out = self.manager.restore(step, args=ocp.args.Composite(
            state=ocp.args.StandardRestore(_strip_empty(abstract)), config=ocp.args.JsonRestore(),
            meta=ocp.args.JsonRestore()))
        return _refill_empty(abstract, out["state"]), out["config"], out["meta"]

    def wait(self) -> None:
        self.manager.wait_until_finished()

    def close(self) -> None:
        self.manager.wait_until_finished()
        self.manager.close()


def read_config(directory: str, step: int | None = None) -> dict:
    """The config JSON stored with a checkpoint, without restoring the state."""
    manager = ocp.CheckpointManager(os.path.abspath(directory))
    step = manager.latest_step() if step is None else step
    if step is None:
        raise FileNotFoundError(f"no checkpoint in {directory}")
    out = manager.restore(step, args=ocp.args.Composite(config=ocp.args.JsonRestore()))
    manager.close()
    return out["config"]


# Orbax refuses zero-size arrays, and mjx.Data has some (e.g. ``act`` for a model without
# activation states). They carry no data: save None in their place and rebuild them from the
# target structure on restore.

def _strip_empty(tree: Any) -> Any:
    return jax.tree.map(lambda x: None if x.size == 0 else x, tree)


def _refill_empty(abstract: Any, restored: Any) -> Any:
    # None counts as a leaf on both sides: the state may hold None fields of its own (e.g. a
    # Transition's optional expert_action), which come back as None too.
    leaves, treedef = jax.tree.flatten(abstract, is_leaf=lambda x: x is None)
    got = jax.tree.leaves(restored, is_leaf=lambda x: x is None)
    if len(got) != len(leaves):
        raise ValueError("restored checkpoint does not match the learner state's structure")
    return treedef.unflatten([jnp.zeros(a.shape, a.dtype) if a is not None and a.size == 0 else r
                              for a, r in zip(leaves, got)])


def export_policy(run_dir: str, out_dir: str, step: int | None = None) -> int:
    """Copy a train.py run's actor (online parameters only) into ``out_dir`` as a small run directory.

    The result (``config.json``, ``metrics.jsonl``, ``checkpoints/<step>/``) loads with
    ``eval.py --checkpoint out_dir`` like the full run, but holds kilobytes instead of the learner
    state (replay buffer, env states, optimizer moments), so trained policies can ship in the repo.
    It also holds the actor for numpy alone (``write_numpy_actor``). Returns the exported step.
    """
    import json
    import shutil

    import numpy as np

    from mjx_assembly.evaluation import load_run, read_run_config

    run = load_run(run_dir, step)
    os.makedirs(out_dir, exist_ok=True)
    config = read_run_config(run_dir)
    with open(os.path.join(out_dir, "config.json"), "w") as f:
        json.dump({**config, "exported_from": {"run_dir": os.path.normpath(run_dir), "step": run.step}},
                  f, indent=1)
    metrics = os.path.join(run_dir, "metrics.jsonl")
    if os.path.exists(metrics):
        shutil.copyfile(metrics, os.path.join(out_dir, "metrics.jsonl"))
    manager = ocp.CheckpointManager(os.path.abspath(os.path.join(out_dir, "checkpoints")),
                                    options=ocp.CheckpointManagerOptions(max_to_keep=1, create=True))
    params = jax.tree.map(np.asarray, run.actor_params)
    manager.save(run.step, args=ocp.args.Composite(
        state=ocp.args.StandardSave({"actor": {"params": params}})), force=True)
    manager.wait_until_finished()
    manager.close()
    write_numpy_actor(run, out_dir)
    return run.step


def write_numpy_actor(run, out_dir: str) -> None:
    """``out_dir/actor.npz`` + ``policy.json`` + ``policy.py``: the actor of ``run`` (an
    ``evaluation.LoadedRun``) in the numpy-only form that ``mjx_assembly.inference.load`` runs."""
    import json
    import shutil

    import numpy as np

    from mjx_assembly import inference
    from mjx_assembly.evaluation import config_dict
    from mjx_assembly.training import build_env

    env = build_env(run.train_config)
    mlp = run.actor_params["params"]["MLP_0"]
    names = sorted(mlp, key=lambda n: int(n.rsplit("_", 1)[1]))
    # networks.Actor: ReLU between the dense layers, tanh on the last.
    activations = ["relu"] * (len(names) - 1) + ["tanh"]
    arrays = {f"{n}/{k}": np.asarray(mlp[n][k], np.float32) for n in names for k in ("kernel", "bias")}
    np.savez(os.path.join(out_dir, "actor.npz"), **arrays)
    layout = run.model.layout
    agents = [{"obs_indices": [int(i) for i, m in zip(ix, mask) if m > 0],
               "action_indices": [int(i) for i in act]}
              for ix, mask, act in zip(layout.obs_indices, layout.obs_mask, layout.action_indices)]
    spec = {
        "format": inference.FORMAT,
        "algo": run.train_config.algo,
        "num_seeds": run.num_seeds,
        "observation": {"size": int(env.obs_size),
                        "fields": [{"name": k, "indices": [int(i) for i in v]}
                                   for k, v in env.obs_layout.items()]},
        "action_size": int(env.action_size),
        "action": ("joint increments, 1 = max_joint_step" if env.config.action_space == "joint" else
                   "Cartesian tip step in the hole frame (env.joint_step_of)"),
        "agents": agents,
        "layers": names,
        "activations": activations,
        "env_config": config_dict(env.config),
        "checkpoint_step": run.step,
    }
    with open(os.path.join(out_dir, "policy.json"), "w") as f:
        json.dump(spec, f, indent=1)
    shutil.copyfile(inference.__file__, os.path.join(out_dir, "policy.py"))


def main() -> None:
    import argparse

    parser = argparse.ArgumentParser(description="Checkpoint tools.")
    sub = parser.add_subparsers(dest="command", required=True)
    export = sub.add_parser("export", help=export_policy.__doc__.splitlines()[0])
    export.add_argument("run_dir")
    export.add_argument("out_dir")
    export.add_argument("--step", type=int, default=None, help="default: the latest")
    args = parser.parse_args()
    step = export_policy(args.run_dir, args.out_dir, args.step)
    print(f"exported {args.run_dir} step {step} -> {args.out_dir}")


if __name__ == "__main__":
    main()
