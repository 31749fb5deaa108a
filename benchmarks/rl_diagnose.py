"""Train a variant of a reward-only preset, then roll its noise-free actor out from fixed
curriculum start levels and say how each episode ended and where.

    python benchmarks/rl_diagnose.py --preset cpu_rl --chunks 100 --variant "base:" \
        --trials 512

Starts are drawn over the whole range u ~ U(0, 1); one row per band of start level u (0: deepest in the bore, 0.5: 30 mm above the entrance on the axis,
1: the paper's start): success / collision / left the workspace / time-out, and for the
time-outs their mean end state (lateral and height from the hole's entrance, orientation error)
and the mean |action| of each agent over the last 20 steps.
"""

from __future__ import annotations

import argparse
import os
import pickle
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_assembly.agents.algorithms import layout_for_env, make_model
from mjx_assembly.env.assembly import make_env
from mjx_assembly.train.config import preset
from mjx_assembly.train.trainer import make_train, seed_key
from rl_sweep import parse_variant


def rollout(env, policy, actor_params, difficulty: float, trials: int, steps: int, seed: int = 0):
    """Noise-free rollouts from curriculum starts u ~ U(0, difficulty): per episode its start level,
    outcome (0 time-out, 1 success, 2 collision, 3 left the workspace), end metrics and the mean
    |action| over its last 20 steps."""
    def one(key):
        state = env.reset_with_hole(*env.reset_inputs(key), difficulty=jnp.float32(difficulty),
                                    paper_prob=jnp.float32(0.0))

        def body(carry, _):
            s, ended, outcome = carry
            a = policy(actor_params, s.obs[None])[0]
            nxt = env.step(s, a)
            m = nxt.metrics
            code = jnp.where(m["success"] > 0, 1, jnp.where(m["collision"] > 0, 2,
                             jnp.where(m["out_of_workspace"] > 0, 3, 0)))
            outcome = jnp.where(ended, outcome, code)
            s = jax.tree.map(lambda n, o: jnp.where(ended, o, n), nxt, s)
            return (s, ended | (code > 0), outcome), jnp.abs(a) * (1 - ended)

        init = (state, jnp.zeros((), bool), jnp.zeros((), jnp.int32))
        (s, _, outcome), acts = jax.lax.scan(body, init, None, length=steps)
        return state.info["start_level"], outcome, s.metrics, acts[-20:].mean(axis=0)

    keys = jax.random.split(jax.random.PRNGKey(seed), trials)
    return jax.device_get(jax.jit(jax.vmap(one), compiler_options=env.compiler_options)(keys))


def summarize(level, outcome, m, act, bands):
    rows = []
    for lo, hi in bands:
        inside = (level >= lo) & (level < hi)
        if not inside.any():
            continue
        o = outcome[inside]
        row = {"band": f"{lo:.2f}-{hi:.2f}", "n": int(inside.sum()), "success": float(np.mean(o == 1)),
               "collision": float(np.mean(o == 2)), "workspace": float(np.mean(o == 3)),
               "timeout": float(np.mean(o == 0))}
        t = inside & (outcome == 0)
        if t.any():
            row.update({"t_lateral_mm": float(m["lateral_error"][t].mean() * 1e3),
                        "t_depth_mm": float(m["depth"][t].mean() * 1e3),
                        "t_angle_deg": float(np.degrees(m["orientation_error"][t].mean())),
                        "t_act_pos": np.round(act[t, :3].mean(0), 3).tolist(),
                        "t_act_rot": np.round(act[t, 3:].mean(0), 3).tolist()})
        rows.append(row)
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default="cpu_rl")
    p.add_argument("--variant", default="base:")
    p.add_argument("--chunks", type=int, default=100)
    p.add_argument("--trials", type=int, default=512)
    p.add_argument("--actor", help="pickle of the trained actor parameters: written after training, "
                                   "or read (and no training) if it exists")
    args = p.parse_args()
    _, settings = parse_variant(args.variant)
    config = preset(args.preset, **settings)
    env = make_env(config.env)
    init, run_chunk = make_train(config, env)
    if args.actor and os.path.exists(args.actor):
        with open(args.actor, "rb") as f:
            actor_params = pickle.load(f)
    else:
        state = jax.jit(init, compiler_options=env.compiler_options)(seed_key(config))
        run_chunk = jax.jit(run_chunk, compiler_options=env.compiler_options)
        t0 = time.time()
        for chunk in range(args.chunks):
            state, metrics = run_chunk(state)
        print(f"trained {args.chunks} chunks in {time.time() - t0:.0f} s; difficulty "
              f"{float(np.mean(metrics['curriculum_difficulty'])):.2f}", flush=True)
        actor_params = jax.device_get(state.actor.params)
        if args.actor:
            with open(args.actor, "wb") as f:
                pickle.dump(actor_params, f)
    model = make_model(config.agent, layout_for_env(config.agent.algo, env), env.obs_size, env.action_size)
    eval_env = make_env(config.env, curriculum_paper_prob=0.0)
    bands = [(0.0, 0.25), (0.25, 0.5), (0.5, 0.525), (0.525, 0.55), (0.55, 0.6), (0.6, 0.75),
             (0.75, 1.01)]
    out = rollout(eval_env, model.policy, actor_params, 1.0, args.trials, config.env.max_episode_steps)
    for row in summarize(*out, bands):
        print("band", {k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items()}, flush=True)

if __name__ == "__main__":
    main()
