"""Success of a policy from the curriculum's start levels at the whole pose error: which part of an
uncertain-pose run's task its actor has learnt, beside the scripted expert from the same starts.

The training metrics' level bands mix exploration noise with the error the curriculum had grown
to (``curriculum_pose_error``); here the actor runs without noise, every start draws the run's full
``hole_*_error``, and the starts of one row lie in a narrow band of levels u (the curriculum's
frontier draw, ``curriculum_frontier_share`` 1). Curriculum starts are placed on the physical
hole's axis, so a policy that goes to the observed axis meets the error there, as from the
paper's start.

    python benchmarks/start_probe.py POLICY --levels 0.3,0.5 --width 0.05 --trials 32 --policy checkpoint expert
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_assembly.env.assembly import make_env
from mjx_assembly.eval.policies import expert_policy, load_run, search_policy
from mjx_assembly.eval.rollout import make_rollout, rollout
from mjx_assembly.names import OUTCOMES


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("checkpoint", help="a run directory or an exported policy folder (its env is probed)")
    p.add_argument("--levels", default="0.3,0.5", help="comma-separated start levels u (top of each band)")
    p.add_argument("--width", type=float, default=0.05, help="width of each band of levels")
    p.add_argument("--trials", type=int, default=32)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--policy", nargs="+", default=["checkpoint", "expert"],
                   choices=["checkpoint", "expert", "search"])
    args = p.parse_args()

    run = load_run(args.checkpoint)
    train_env = run.train_config.env
    if not train_env.start_curriculum:
        raise SystemExit(f"start_probe: {args.checkpoint} was not trained with the start-state curriculum")
    cfg = train_env.replace(curriculum_pose_error=0.0, curriculum_pose_error_from=0.0,
                            curriculum_frontier_share=1.0, curriculum_frontier_width=args.width)
    env = make_env(cfg)
    policies = {"checkpoint": lambda: run.policy(), "expert": lambda: expert_policy(env),
                "search": lambda: search_policy(env)}
    keys = jax.random.split(jax.random.PRNGKey(args.seed), args.trials)
    print(f"start_probe: {args.checkpoint} (chunk {run.step}), {args.trials} trials per row, "
          f"pose error {cfg.hole_lateral_error * 1e3:g} mm / {np.degrees(cfg.hole_tilt_error):g}° "
          f"({cfg.pose_error_distribution}), {cfg.max_episode_steps} steps")
    print("| policy | start levels u | " + " | ".join(OUTCOMES) + " | mean length |")
    print("|---|---|" + "---|" * len(OUTCOMES) + "---|")
    steps = cfg.max_episode_steps
    for name in args.policy:
        policy = policies[name]()
        compiled = make_rollout(env, policy, chunk_steps=25)   # one compile for every level
        for level in (float(x) for x in args.levels.split(",")):
            t0 = time.time()
            # Curriculum starts only, of levels within --width below `level` (the frontier draw).
            starts = {"difficulty": jnp.full(args.trials, level, jnp.float32),
                      "paper_prob": jnp.zeros(args.trials, jnp.float32)}
            rec, _ = rollout(env, policy, keys, steps, compiled=compiled, reset_args=starts)
            counts = " | ".join(str(int(rec[o].sum())) for o in OUTCOMES)
            print(f"| {name} | {max(level - args.width, 0):.2f}-{level:.2f} | {counts} | "
                  f"{rec['length'].mean():.0f} |  ({time.time() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
