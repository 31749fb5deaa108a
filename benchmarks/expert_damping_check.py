"""The scripted expert in the reward-only presets' env (``gpu_rl``: Cartesian actions solved with
``cartesian_damping`` 0.01) and in the same env at the default damping (1e-4): success, collision
and mean length of its deterministic trials at the paper's test conditions, experiment 1.

    python benchmarks/expert_damping_check.py --backend kinematic --trials 8
    python benchmarks/expert_damping_check.py --backend mjx --trials 2
"""

from __future__ import annotations

import argparse

from mjx_assembly import make_env
from mjx_assembly.eval import rollout
from mjx_assembly.eval.config import EvalConfig, eval_env_config
from mjx_assembly.eval.policies import expert_policy
from mjx_assembly.train.config import preset


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--backend", choices=("kinematic", "mjx"), default="kinematic")
    parser.add_argument("--trials", type=int, default=8)
    parser.add_argument("--max-steps", type=int, default=300)
    args = parser.parse_args()
    base = preset("gpu_rl").env
    for damping in (base.cartesian_damping, 1e-4):
        env = make_env(eval_env_config(base.replace(backend=args.backend, cartesian_damping=damping), 1))
        records = rollout.evaluate_policy(env, expert_policy(env),
                                          EvalConfig(trials=args.trials, max_steps=args.max_steps),
                                          progress=None)
        print(f"{args.backend}, cartesian_damping {damping:g}: success {records['success'].mean():.2f}, "
              f"collision {records['collision'].mean():.2f}, mean length {records['length'].mean():.1f} steps")


if __name__ == "__main__":
    main()
