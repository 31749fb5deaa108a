"""Env steps per second while training, beside the env alone, and compile times.

    python benchmarks/train_throughput.py                          # GPU: gpu preset, 1024..4096 envs
    python benchmarks/train_throughput.py --backend kinematic --num-envs 16 64 --preset cpu

For each env count: (1) the env alone, a jitted ``lax.scan`` of vmapped ``env.step`` with random
actions; (2) the full training chunk of ``make_train`` (env step + replay add + updates); (3) the
chunk's updates alone (``steps_per_chunk x updates_per_step`` sample-and-update steps on the replay
that (2) filled). "Time spent learning" is (3)'s share of (2). (1) cannot give that share: MJX's
cost depends on the actions, and on an H100 the random-action env alone ran *slower* than training
(benchmarks/RESULTS.md, session 5). Times exclude compilation, which is reported separately.
Prints a markdown table (paste into benchmarks/RESULTS.md) and optionally writes it as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

from mjx_assembly.agents.algorithms import Nets, layout_for_env, make_model  # noqa: E402
from mjx_assembly.train.config import preset  # noqa: E402
from mjx_assembly.env.assembly import make_env  # noqa: E402
from mjx_assembly.train.trainer import make_train, make_updates  # noqa: E402


def env_alone(env, num_envs: int, steps: int, repeats: int) -> tuple[float, float]:
    """(compile seconds, env steps per second) of ``steps`` vector steps of random actions."""

    def run(carry):
        state, key = carry

        def body(c, _):
            s, k = c
            k, ka = jax.random.split(k)
            a = jax.random.uniform(ka, (num_envs, env.action_size), minval=-1.0, maxval=1.0)
            return (jax.vmap(env.step)(s, a), k), None

        return jax.lax.scan(body, (state, key), None, length=steps)[0]

    reset = jax.jit(jax.vmap(env.reset), compiler_options=env.compiler_options)
    state = reset(jax.random.split(jax.random.PRNGKey(0), num_envs))
    t = time.time()
    compiled = jax.jit(run, compiler_options=env.compiler_options).lower(
        (state, jax.random.PRNGKey(1))).compile()
    compile_s = time.time() - t
    carry = jax.block_until_ready(compiled((state, jax.random.PRNGKey(1))))  # warm
    t = time.time()
    for _ in range(repeats):
        carry = compiled(carry)
    jax.block_until_ready(carry)
    return compile_s, repeats * steps * num_envs / (time.time() - t)


def training(config, env, repeats: int):
    """(compile seconds, env steps per second, updates per second, learner state) of training
    chunks past warm-up."""
    init, run_chunk = make_train(config, env)
    state = jax.jit(init, compiler_options=env.compiler_options)(jax.random.PRNGKey(0))
    t = time.time()
    compiled = jax.jit(run_chunk, compiler_options=env.compiler_options).lower(state).compile()
    compile_s = time.time() - t
    # Run past the random-action warm-up so that every timed step also updates.
    while int(jax.device_get(state.counters.vector_steps).min()) <= config.warmup_vector_steps:
        state, _ = compiled(state)
    jax.block_until_ready(state)
    t = time.time()
    for _ in range(repeats):
        state, metrics = compiled(state)
    jax.block_until_ready(metrics)
    dt = time.time() - t
    steps = repeats * config.steps_per_chunk * config.num_envs * config.num_seeds
    updates = repeats * config.steps_per_chunk * config.updates_per_step * config.num_seeds
    return compile_s, steps / dt, updates / dt, state


def updates_alone(config, env, state, repeats: int) -> float:
    """Seconds per chunk of the chunk's updates alone: ``steps_per_chunk`` calls of the trainer's
    own ``make_updates`` step on the replay of ``state`` (one seed), without stepping the envs."""
    if config.num_seeds != 1:
        raise SystemExit("updates_alone measures one seed; run with the preset's num_seeds = 1")
    model = make_model(config.agent, layout_for_env(config.agent.algo, env), int(env.obs_size),
                       int(env.action_size))
    updates = make_updates(config, model)

    def run(nets, key):
        def one(nets, inp):
            k, i = inp
            return updates(nets, state.replay, k, state.counters.updates + i * config.updates_per_step)[0], None

        steps = config.steps_per_chunk
        return jax.lax.scan(one, nets, (jax.random.split(key, steps), jnp.arange(steps)))[0]

    nets = Nets(state.actor, state.global_critic, state.local_critic)
    compiled = jax.jit(run).lower(nets, jax.random.PRNGKey(2)).compile()
    nets = jax.block_until_ready(compiled(nets, jax.random.PRNGKey(3)))  # warm
    t = time.time()
    for r in range(repeats):
        nets = compiled(nets, jax.random.PRNGKey(4 + r))
    jax.block_until_ready(nets)
    return (time.time() - t) / repeats


def main() -> None:
    on_gpu = jax.default_backend() in ("gpu", "cuda", "rocm")
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default="gpu" if on_gpu else "cpu", help="training preset (gpu|paper|cpu)")
    p.add_argument("--algo", default="dmddpg", choices=("dmddpg", "maddpg", "ddpg"))
    p.add_argument("--task", default="square", choices=("square", "round"))
    p.add_argument("--backend", default=None, choices=("mjx", "kinematic"), help="default: the preset's")
    p.add_argument("--num-envs", type=int, nargs="+", default=[1024, 4096] if on_gpu else [16])
    p.add_argument("--steps-per-chunk", type=int, default=50)
    p.add_argument("--repeats", type=int, default=3, help="timed chunks per measurement")
    p.add_argument("--json", default=None, help="also write the rows to this JSON file")
    args = p.parse_args()

    rows = []
    for n in args.num_envs:
        overrides = dict(algo=args.algo, task=args.task, num_envs=n, steps_per_chunk=args.steps_per_chunk,
                         warmup_steps=n)  # one vector step of warm-up
        if args.backend:
            overrides["backend"] = args.backend
        config = preset(args.preset, **overrides)
        env = make_env(config.env)
        env_compile, env_sps = env_alone(env, n, args.steps_per_chunk, args.repeats)
        train_compile, train_sps, ups, state = training(config, env, args.repeats)
        chunk_s = config.steps_per_chunk * n / train_sps
        updates_s = updates_alone(config, env, state, args.repeats)
        rows.append(dict(device=str(jax.devices()[0].device_kind), backend=config.env.backend, algo=args.algo,
                         num_envs=n, batch_size=config.batch_size, updates_per_step=config.updates_per_step,
                         env_steps_per_sec=env_sps, train_env_steps_per_sec=train_sps,
                         updates_per_sec=ups, train_chunk_s=chunk_s, updates_alone_chunk_s=updates_s,
                         learning_share=updates_s / chunk_s,
                         env_compile_s=env_compile, train_compile_s=train_compile))
        print(f"done {n} envs", file=sys.stderr, flush=True)

    print("| device | backend | algo | envs | batch | upd/step | env alone steps/s | training steps/s "
          "| updates/s | chunk: training / updates alone (s) | time spent learning | compile env / train (s) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['device']} | {r['backend']} | {r['algo']} | {r['num_envs']} | {r['batch_size']} | "
              f"{r['updates_per_step']} | {r['env_steps_per_sec']:,.0f} | {r['train_env_steps_per_sec']:,.0f} | "
              f"{r['updates_per_sec']:,.0f} | {r['train_chunk_s']:.3f} / {r['updates_alone_chunk_s']:.3f} | "
              f"{r['learning_share']:.0%} | {r['env_compile_s']:.1f} / {r['train_compile_s']:.1f} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)


if __name__ == "__main__":
    main()
