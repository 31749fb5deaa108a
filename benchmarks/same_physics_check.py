"""Check that env_throughput.py's *moving* raw baseline does the env's physics, bit for bit.

The env loop and the moving raw loop get the same random actions from the same start; if their
joint angles agree exactly after every step, the time difference between them is the env's own
work (rewards, sensors, observations, collision test, auto-reset), nothing else.

    python benchmarks/same_physics_check.py --envs 4 --steps 10
"""

import argparse

import jax
import jax.numpy as jnp

from mjx_assembly import make_env
from mjx_assembly.env.assembly import full_float32


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--envs", type=int, default=4)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--task", choices=("square", "round"), default="square")
    args = parser.parse_args()
    env = make_env(task=args.task)
    reset = jax.jit(jax.vmap(env.reset), compiler_options=env.compiler_options)
    state = reset(jax.random.split(jax.random.PRNGKey(0), args.envs))
    data, target = state.data, state.info["target"]
    lower, upper = env.joint_range[:, 0], env.joint_range[:, 1]
    step = jax.jit(jax.vmap(env.step), compiler_options=env.compiler_options)
    physics = jax.jit(jax.vmap(full_float32(lambda d, a, b: env._physics(d, a, b)[0])),
                      compiler_options=env.compiler_options)
    worst = 0.0
    for key in jax.random.split(jax.random.PRNGKey(1), args.steps):  # env_throughput's actions
        action = jax.random.uniform(key, (args.envs, 6), minval=-1.0, maxval=1.0)
        state = step(state, action)
        new = jnp.clip(target + action * env.config.max_joint_step, lower, upper)
        data, target = physics(data, target, new), new
        worst = max(worst, float(jnp.max(jnp.abs(state.data.qpos - data.qpos))))
    print(f"{args.task}, {args.envs} envs x {args.steps} steps: episodes ended {int(state.done.sum())}, "
          f"max |qpos(env) - qpos(moving raw)| = {worst:.3e} rad on {jax.devices()[0].platform}")


if __name__ == "__main__":
    main()
