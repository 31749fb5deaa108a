"""MJX programs on a CPU compiled with XLA's default CPU fusion emitters against the older ones
(``xla_cpu_use_fusion_emitters=False``, what ``AssemblyEnv.compiler_options`` asks for there), and
the older ones at lower LLVM optimization levels of the CPU backend (1 and 0; the default is 3).

    JAX_PLATFORMS=cpu python benchmarks/cpu_emitters.py --envs 2 --steps 30
    JAX_PLATFORMS=cpu python benchmarks/cpu_emitters.py --variants older_emitters older_emitters_O1

Per variant: the compile time and the run time of ``--steps`` env steps of random actions in one
jitted ``lax.scan`` (MJX, both holes), of the scripted expert's eval rollout (``evaluate_policy``,
one compile, then a timed second call), and of a small training chunk on MJX; and whether the final
joint angles, observations and rewards of the env loop are bit for bit the same.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import numpy as np

from mjx_assembly import make_env
from mjx_assembly.env import assembly
from mjx_assembly.eval.config import EvalConfig
from mjx_assembly.eval.policies import expert_policy
from mjx_assembly.eval.rollout import compile_rollout, evaluate_policy
from mjx_assembly.train.config import preset
from mjx_assembly.train.trainer import make_train

_OLDER = {"xla_cpu_use_fusion_emitters": False}
# The LLVM optimization level of XLA's CPU backend (default 3) on top of the older emitters.
VARIANTS = {"xla_defaults": None, "older_emitters": _OLDER,
            "older_emitters_O1": {**_OLDER, "xla_backend_optimization_level": 1},
            "older_emitters_O0": {**_OLDER, "xla_backend_optimization_level": 0}}
ORIGINAL = assembly.compiler_options


def _timed(fn, *args):
    start = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    return out, time.perf_counter() - start


def env_loop(task: str, envs: int, steps: int, options) -> tuple[dict, dict]:
    env = make_env(task=task)
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), envs))
    actions = jax.random.uniform(jax.random.PRNGKey(1), (steps, envs, 6), minval=-1.0, maxval=1.0)

    def loop(state, actions):
        return jax.lax.scan(lambda s, a: (jax.vmap(env.step)(s, a), None), state, actions)[0]

    start = time.perf_counter()
    compiled = jax.jit(loop, compiler_options=options).lower(state, actions).compile()
    compile_s = time.perf_counter() - start
    _timed(compiled, state, actions)
    out, run_s = _timed(compiled, state, actions)
    final = {"qpos": np.asarray(out.data.qpos), "obs": np.asarray(out.obs), "reward": np.asarray(out.reward)}
    return {"compile_s": round(compile_s, 1), "env_steps_per_s": round(envs * steps / run_s, 1)}, final


def expert_eval(task: str, trials: int, options) -> dict:
    env = make_env(task=task)
    assembly.compiler_options = lambda backend: options  # what env.compiler_options returns
    try:
        config = EvalConfig(trials=trials, batch_trials=trials)
        policy = expert_policy(env)
        start = time.perf_counter()
        compiled = compile_rollout(env, policy, config)
        first = evaluate_policy(env, policy, config, compiled=compiled)
        compile_and_first_s = time.perf_counter() - start
        start = time.perf_counter()
        second = evaluate_policy(env, policy, config, compiled=compiled)
        second_s = time.perf_counter() - start
    finally:
        assembly.compiler_options = ORIGINAL
    return {"compile_and_first_s": round(compile_and_first_s, 1), "second_call_s": round(second_s, 1),
            "success": int(np.sum(second["success"])), "same_records": bool(
                all(np.array_equal(first[k], second[k]) for k in first))}


def train_chunk(options) -> dict:
    config = preset("cpu", backend="mjx", num_envs=2, hidden_width=16, batch_size=8, updates_per_step=1,
                    steps_per_chunk=4, warmup_steps=4, replay_capacity=64, max_episode_steps=10)
    env = make_env(config.env)
    init, run_chunk = make_train(config, env)
    state = jax.jit(init, compiler_options=options)(jax.random.PRNGKey(0))
    start = time.perf_counter()
    compiled = jax.jit(run_chunk, compiler_options=options).lower(state).compile()
    compile_s = time.perf_counter() - start
    (state, _), _ = _timed(compiled, state)  # the first call, untimed: warms the chunk up
    _, run_s = _timed(compiled, state)
    return {"compile_s": round(compile_s, 1), "chunk_s": round(run_s, 2)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", type=int, default=2)
    p.add_argument("--steps", type=int, default=30)
    p.add_argument("--trials", type=int, default=2)
    p.add_argument("--variants", nargs="+", choices=tuple(VARIANTS), default=list(VARIANTS),
                   help="which compiler options to measure; the first is the reference of the bit check")
    args = p.parse_args()
    assert jax.default_backend() == "cpu", "a CPU benchmark: run with JAX_PLATFORMS=cpu"
    finals = {}
    for name in args.variants:
        options = VARIANTS[name]
        row = {"variant": name, "jax": jax.__version__}
        for task in ("square", "round"):
            row[f"env_loop_{task}"], finals[name, task] = env_loop(task, args.envs, args.steps, options)
        row["expert_eval_square"] = expert_eval("square", args.trials, options)
        row["train_chunk_mjx"] = train_chunk(options)
        print(json.dumps(row), flush=True)
    reference = args.variants[0]
    for name in args.variants[1:]:
        for task in ("square", "round"):
            a, b = finals[reference, task], finals[name, task]
            print(json.dumps({"task": task, "variant": name, "against": reference,
                              "bit_identical": {k: bool(np.array_equal(a[k], b[k])) for k in a},
                              "max_abs_diff": {k: float(np.abs(a[k] - b[k]).max()) for k in a}}))


if __name__ == "__main__":
    main()
