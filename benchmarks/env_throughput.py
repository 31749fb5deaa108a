"""Env steps per second of the assembly env against raw ``mjx.step`` of the same model.

    python benchmarks/env_throughput.py --envs 256 1024 4096 16384 --task square --steps 20

All loops run ``--steps`` env steps inside one jitted ``lax.scan`` (no host round trips). Two raw
baselines do the same number of ``mjx.step`` substeps: *still* holds the servo target constant (the
arm rests, so MJX's solver converges in few iterations), *moving* drives the servos with the same
random 3° increments and linear ramp as the env. The env's overhead is measured against *moving*:
the difference is the env's own work (FK, rewards, collision test, observations, auto-reset), not
the physics of a moving arm.
Timing: compile once, warm up once, then the median of ``--repeats`` timed calls.
"""

from __future__ import annotations

import argparse
import functools
import json
import statistics
import time

import jax
import jax.numpy as jnp

from mjx_assembly import make_env  # imports mujoco.mjx without its Warp notices (mjx_assembly._quiet)
from mjx_assembly.env.assembly import full_float32
from mjx_assembly.train.config import PRESETS, preset
from mujoco import mjx


def _time(fn, *args, repeats: int):
    start = time.perf_counter()
    out = fn(*args)
    jax.block_until_ready(out)
    compile_s = time.perf_counter() - start
    jax.block_until_ready(fn(*args))
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - start)
    return compile_s, statistics.median(times)


def bench(task: str, num_envs: int, steps: int, repeats: int, preset_name: str | None = None,
          env_only: bool = False) -> dict:
    # A train.py preset's env is what a trainer steps (its episode length, curriculum, observation);
    # without one, the default EnvConfig.
    env = make_env(preset(preset_name, task=task).env) if preset_name else make_env(task=task)
    substeps = env.config.substeps
    keys = jax.random.split(jax.random.PRNGKey(0), num_envs)
    state = jax.jit(jax.vmap(env.reset), compiler_options=env.compiler_options)(keys)

    @functools.partial(jax.jit, compiler_options=env.compiler_options)
    def env_loop(state, key):
        def body(s, k):
            action = jax.random.uniform(k, (num_envs, 6), minval=-1.0, maxval=1.0)
            return jax.vmap(env.step)(s, action), None
        state, _ = jax.lax.scan(body, state, jax.random.split(key, steps))
        return state

    # The raw loops trace full-float32 matmuls like the env (env.full_float32): TF32 physics is
    # faster on a GPU but wrong for this task, so it is no baseline.
    @functools.partial(jax.jit, compiler_options=env.compiler_options)
    @full_float32
    def raw_loop(data):
        def body(d, _):
            return jax.vmap(mjx.step, in_axes=(None, 0))(env.mjx_model, d), None
        data, _ = jax.lax.scan(body, data, None, length=steps * substeps)
        return data

    lower, upper = env.joint_range[:, 0], env.joint_range[:, 1]

    @functools.partial(jax.jit, compiler_options=env.compiler_options)
    @full_float32
    def raw_moving_loop(data, target, key):
        def env_step(carry, k):
            d, prev = carry
            action = jax.random.uniform(k, (num_envs, 6), minval=-1.0, maxval=1.0)
            new = jnp.clip(prev + action * env.config.max_joint_step, lower, upper)
            # The env's own servo ramp and substeps, without anything else of its step.
            return (jax.vmap(lambda *a: env._physics(*a)[0])(d, prev, new), new), None
        (data, target), _ = jax.lax.scan(env_step, (data, target), jax.random.split(key, steps))
        return data

    env_compile, env_time = _time(env_loop, state, jax.random.PRNGKey(1), repeats=repeats)
    env_sps = num_envs * steps / env_time
    row = {"task": task, "preset": preset_name, "num_envs": num_envs, "substeps": substeps,
           "env_steps_per_s": env_sps, "env_physics_steps_per_s": env_sps * substeps,
           "env_compile_s": env_compile}
    if env_only:
        return row
    raw_compile, raw_time = _time(raw_loop, state.data, repeats=repeats)
    moving_compile, moving_time = _time(raw_moving_loop, state.data, state.info["target"],
                                        jax.random.PRNGKey(1), repeats=repeats)
    raw_sps = num_envs * steps / raw_time
    moving_sps = num_envs * steps / moving_time
    return {
        **row, "raw_env_steps_per_s": raw_sps, "raw_physics_steps_per_s": raw_sps * substeps,
        "raw_moving_physics_steps_per_s": moving_sps * substeps,
        "env_overhead_pct": 100.0 * (env_time / moving_time - 1.0),
        "raw_compile_s": raw_compile, "raw_moving_compile_s": moving_compile,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--envs", type=int, nargs="+", default=[256, 1024, 4096, 16384])
    parser.add_argument("--task", nargs="+", default=["square"], choices=["square", "round"])
    parser.add_argument("--steps", type=int, default=20, help="env steps per timed call")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--preset", default=None, choices=sorted(PRESETS),
                        help="time the env this train.py preset builds (default: EnvConfig's defaults)")
    parser.add_argument("--env-only", action="store_true",
                        help="time the env alone, without the two raw mjx.step baselines")
    parser.add_argument("--json", default=None, help="write the rows here as JSON")
    args = parser.parse_args()
    print(f"device: {jax.devices()[0].device_kind}  jax {jax.__version__}")
    rows = []
    for task in args.task:
        for n in args.envs:
            row = bench(task, n, args.steps, args.repeats, args.preset, args.env_only)
            rows.append(row)
            print(json.dumps(row), flush=True)
    print("\n| task | envs | env steps/s | physics steps/s (env) | raw mjx, moving | raw mjx, still | "
          "env overhead vs moving | compile env / moving / still (s) |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        if args.env_only:
            print(f"| {r['task']} | {r['num_envs']} | {r['env_steps_per_s']:,.0f} | "
                  f"{r['env_physics_steps_per_s']:,.0f} | - | - | - | {r['env_compile_s']:.1f} / - / - |")
            continue
        print(f"| {r['task']} | {r['num_envs']} | {r['env_steps_per_s']:,.0f} | {r['env_physics_steps_per_s']:,.0f} | "
              f"{r['raw_moving_physics_steps_per_s']:,.0f} | {r['raw_physics_steps_per_s']:,.0f} | "
              f"{r['env_overhead_pct']:+.1f}% | {r['env_compile_s']:.1f} / {r['raw_moving_compile_s']:.1f} / "
              f"{r['raw_compile_s']:.1f} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
