"""Export a trained actor: a small run directory that eval.py and the viewer load, plus the actor
for numpy alone (``mjx_assembly.inference``).

    python -m mjx_assembly.eval.export RUN_DIR OUT_DIR [--step N]
"""

from __future__ import annotations

import json
import os
import shutil
import sys

import numpy as np

from mjx_assembly import inference
from mjx_assembly.cli_fields import OneLineParser
from mjx_assembly.env.assembly import make_env
from mjx_assembly.eval.config import EvalError
from mjx_assembly.eval.policies import LoadedRun, load_run, read_run_config
from mjx_assembly.eval.writers import config_dict
from mjx_assembly.train.checkpoint import save_actor
from mjx_assembly.train.logs import metrics_file


def export_policy(run_dir: str, out_dir: str, step: int | None = None) -> int:
    """Copy a train.py run's evaluated actor (``load_run``: the online parameters, or their slow
    average with ``actor_average_rate > 0``) into ``out_dir`` as a small run directory.

    The result (``config.json``, the run's metrics file, ``checkpoints/<step>/``) loads with
    ``eval.py --checkpoint out_dir`` like the full run, but holds kilobytes instead of the learner
    state (replay buffer, env states, optimizer moments), so trained policies can ship in the repo.
    It also holds the actor for numpy alone (``write_numpy_actor``). Returns the exported step.
    """
    run = load_run(run_dir, step)
    os.makedirs(out_dir, exist_ok=True)
    config = read_run_config(run_dir)
    with open(os.path.join(out_dir, "config.json"), "w") as f:
        json.dump({**config, "exported_from": {"run_dir": os.path.normpath(run_dir), "step": run.step,
                                               "actor": run.actor}},
                  f, indent=1)
    metrics = metrics_file(run_dir)
    if metrics is not None:
        shutil.copyfile(metrics, os.path.join(out_dir, os.path.basename(metrics)))
    save_actor(os.path.join(out_dir, "checkpoints"), run.step, run.actor_params)
    write_numpy_actor(run, out_dir)
    return run.step


def write_numpy_actor(run: LoadedRun, out_dir: str) -> None:
    """``out_dir/actor.npz`` + ``policy.json`` + ``policy.py``: the actor of ``run`` in the
    numpy-only form that ``mjx_assembly.inference.load`` runs."""
    env = make_env(run.train_config.env)
    mlp = run.actor_params["params"]["MLP_0"]
    names = sorted(mlp, key=lambda n: int(n.rsplit("_", 1)[1]))
    # agents.networks.Actor: ReLU between the dense layers, tanh on the last.
    activations = ["relu"] * (len(names) - 1) + ["tanh"]
    arrays = {f"{n}/{k}": np.asarray(mlp[n][k], np.float32) for n in names for k in ("kernel", "bias")}
    np.savez(os.path.join(out_dir, "actor.npz"), **arrays)
    layout = run.model.layout
    agents = [{"obs_indices": [int(i) for i, m in zip(ix, mask) if m > 0],
               "action_indices": [int(i) for i in act]}
              for ix, mask, act in zip(layout.obs_indices, layout.obs_mask, layout.action_indices)]
    spec = {
        "format": inference.FORMAT,
        "algo": run.train_config.agent.algo,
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


def read_numpy_actor(out_dir: str) -> dict:
    """The actor's flax parameter tree from ``out_dir/actor.npz``: the inverse of
    ``write_numpy_actor``, for an export whose orbax checkpoint was lost."""
    mlp: dict = {}
    with np.load(os.path.join(out_dir, "actor.npz")) as arrays:
        for key in arrays.files:
            layer, leaf = key.split("/")
            mlp.setdefault(layer, {})[leaf] = np.asarray(arrays[key])
    return {"params": {"MLP_0": mlp}}


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(prog="python -m mjx_assembly.eval.export", label="export",
                           description=export_policy.__doc__.splitlines()[0])
    parser.add_argument("run_dir", help="a train.py run directory")
    parser.add_argument("out_dir", help="where to write the exported actor")
    parser.add_argument("--step", type=int, default=None, help="default: the latest")
    args = parser.parse_args(argv)
    try:
        step = export_policy(args.run_dir, args.out_dir, args.step)
    except EvalError as e:
        parser.error(str(e))
    print(f"exported {args.run_dir} step {step} -> {args.out_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
