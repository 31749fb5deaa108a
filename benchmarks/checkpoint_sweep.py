"""Evaluate every saved checkpoint of a run from the paper's start: does success hold once reached?

    python benchmarks/checkpoint_sweep.py runs/rl_s0 --trials 32 --start-noise 0.01

One row per checkpoint step: success / collision / time-out of ``--trials`` noise-free trials at
the paper's test conditions (eval.py's, experiment ``--experiment``), and, with ``--start-noise``,
the same with that much uniform joint noise (rad) on the start pose, since from the exact paper
pose and a fixed hole every trial is one and the same trajectory. One compiled rollout serves every
step (the actor parameters are an argument of the compiled program).

With ``--window W`` each row's actor is the uniform average of the weights of the W saved steps up
to it (rows start at the W-th step): what a slow average of the actor (``actor_average_rate``) would
have given a run trained without one.

``--seed`` and ``--env`` are eval.py's: with a pose set drawn per trial (``--env hole_tilt_axis_range=...``)
two seeds give two disjoint pose sets, one to choose the checkpoint by and one to report it on.
``--choose`` ends with one more line, ``{"chosen": STEP}``: the step with the most successes (the
later one on a tie), the one to evaluate on the other seed's poses. A run's snapshots
(``train.py --snapshot-every N``) are swept as ``RUN/snapshots``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import jax
import numpy as np

from mjx_assembly.cli_fields import parse_assignments
from mjx_assembly.env.assembly import make_env
from mjx_assembly.eval.config import EvalConfig, eval_env_config
from mjx_assembly.eval.policies import load_run
from mjx_assembly.eval.rollout import compile_rollout, evaluate_policy
from mjx_assembly.train.checkpoint import checkpoint_steps


def rates(records: dict) -> dict:
    return {k: round(float(np.mean(records[k])), 3) for k in ("success", "collision", "timeout")}


def averaged(runs: list, window: int):
    """Each run from the ``window``-th on, its actor replaced by the mean of the last ``window``."""
    for i in range(window - 1, len(runs)):
        group = [r.actor_params for r in runs[i + 1 - window:i + 1]]
        mean = jax.tree.map(lambda *x: np.mean(np.stack(x), axis=0), *group)
        yield dataclasses.replace(runs[i], actor_params=mean)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run_dir")
    p.add_argument("--trials", type=int, default=32)
    p.add_argument("--experiment", type=int, default=1)
    p.add_argument("--backend", default="kinematic", choices=("kinematic", "mjx"))
    p.add_argument("--start-noise", type=float, default=0.0)
    p.add_argument("--every", type=int, default=1, help="evaluate every N-th saved step")
    p.add_argument("--from-step", type=int, default=0,
                   help="skip the saved steps before this one (a failing actor's trials run to the "
                        "time limit, so the steps before a run first succeeds cost the most)")
    p.add_argument("--window", type=int, default=1,
                   help="average the actor's weights over this many saved steps (1: each step's own)")
    p.add_argument("--seed", type=int, default=0,
                   help="eval.py's --seed: the trials' keys (hole poses where the env draws them)")
    p.add_argument("--env", action="append", default=[], metavar="FIELD=JSON",
                   help="an EnvConfig field on top of the experiment's test conditions, as eval.py's --env")
    p.add_argument("--choose", action="store_true",
                   help='end with {"chosen": STEP}, the step of most successes (the later on a tie)')
    args = p.parse_args()

    steps = [s for s in checkpoint_steps(f"{args.run_dir}/checkpoints") if s >= args.from_step]
    if not steps:
        p.error(f"no saved step >= {args.from_step} in {args.run_dir}/checkpoints")
    steps = steps[::-1][::args.every][::-1]
    if len(steps) < args.window:
        p.error(f"--window {args.window} needs {args.window} saved steps, {len(steps)} from step "
                f"{args.from_step} on: {steps}")
    runs = (load_run(args.run_dir, step) for step in steps)
    if args.window > 1:
        runs = averaged(list(runs), args.window)
    first = next(runs)
    base = eval_env_config(first.train_config.env, args.experiment).replace(
        backend=args.backend, **dict(parse_assignments(p, args.env, "--env")))
    envs = {"paper": make_env(base)}
    if args.start_noise > 0:
        envs["noisy"] = make_env(base.replace(start_noise=args.start_noise))
    config = EvalConfig(trials=args.trials, seed=args.seed)
    compiled = {name: compile_rollout(env, first.policy(), config) for name, env in envs.items()}
    best = None
    for run in (first, *runs):
        policy = run.policy()
        row = {"step": run.step}
        for name, env in envs.items():
            row[name] = rates(evaluate_policy(env, policy, config, compiled=compiled[name]))
        print(json.dumps(row), flush=True)
        if best is None or row["paper"]["success"] >= best[0]:
            best = (row["paper"]["success"], run.step)
    if args.choose:
        print(json.dumps({"chosen": best[1]}), flush=True)


if __name__ == "__main__":
    main()
