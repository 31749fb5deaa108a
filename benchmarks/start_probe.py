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

ENDS = ("success", "collision", "out_of_workspace")
"""The outcomes (``names.OUTCOMES``) that end an episode and that a row counts; the other trials
reach the step limit."""


def make_probe(env, policy):
    """``probe(keys, level) -> (outcome flags [3, N], lengths [N])`` for one policy, jitted: each
    trial's first episode from a start of level within ``curriculum_frontier_width`` below ``level``."""
    steps = env.config.max_episode_steps

    def one_reset(key, level):
        return env.reset_with_hole(*env.reset_inputs(key), difficulty=level, paper_prob=jnp.float32(0.0))

    @jax.jit
    def probe(keys, level):
        states = jax.vmap(one_reset, in_axes=(0, None))(keys, level)
        n = keys.shape[0]
        init = (states, jnp.ones(n, bool), jnp.zeros((len(ENDS), n), bool), jnp.zeros(n, jnp.int32))

        def body(carry, _):
            s, alive, ends, length = carry
            nxt = jax.vmap(env.step)(s, jax.vmap(policy)(s))
            ended = alive & (nxt.done > 0)
            ends = jnp.stack([jnp.where(ended, nxt.metrics[o] > 0, e) for o, e in zip(ENDS, ends)])
            return (nxt, alive & ~ended, ends, length + alive), None

        (_, _, ends, length), _ = jax.lax.scan(body, init, None, length=steps)
        return ends, length

    return probe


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
    print("| policy | start levels u | success | collision | left workspace | timeout | mean length |")
    print("|---|---|---|---|---|---|---|")
    for name in args.policy:
        probe = make_probe(env, policies[name]())
        for level in (float(x) for x in args.levels.split(",")):
            t0 = time.time()
            ends, length = jax.device_get(probe(keys, jnp.float32(level)))
            counts = ends.sum(axis=1)
            timeout = args.trials - int(counts.sum())
            print(f"| {name} | {max(level - args.width, 0):.2f}-{level:.2f} | {counts[0]} | {counts[1]} | "
                  f"{counts[2]} | {timeout} | {length.mean():.0f} |  ({time.time() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
