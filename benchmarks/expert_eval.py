"""The scripted expert on both holes and all four experiments of Sec 5.3, many trials each.

    python benchmarks/expert_eval.py --trials 1024 --steps 160

A trial is one env's first episode; time per assembly is the episode length in simulated seconds
over successful trials.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_assembly import experiment_config, make_env
from mjx_assembly.expert import ExpertConfig, make_expert


def run(task: str, experiment: int, trials: int, steps: int, seed: int, insert_step: float) -> dict:
    env = make_env(task, config=experiment_config(experiment).replace(task=task))
    policy = make_expert(env, ExpertConfig(insert_step=insert_step))

    @jax.jit
    def rollout(key):
        state = jax.vmap(env.reset)(jax.random.split(key, trials))

        def body(carry, _):
            state, alive = carry
            nxt = jax.vmap(env.step)(state, jax.vmap(policy)(state))
            ended = nxt.done * alive
            out = {k: nxt.metrics[k] * ended for k in
                   ("success", "collision", "out_of_workspace", "nan", "episode_length",
                    "lateral_error", "depth", "force_rate", "torque_rate")}
            out["truncated"] = nxt.info["truncated"] * ended
            out["ended"] = ended
            return (nxt, alive * (1 - nxt.done)), out

        _, out = jax.lax.scan(body, (state, jnp.ones(trials)), None, length=steps)
        return jax.tree.map(lambda x: x.sum(0), out)

    start = time.perf_counter()
    out = jax.tree.map(np.asarray, rollout(jax.random.PRNGKey(seed)))
    wall = time.perf_counter() - start
    ok = out["success"] > 0
    times = out["episode_length"][ok] * env.config.control_dt
    fail = ~ok
    return {
        "task": task, "experiment": experiment, "trials": trials,
        "success_rate": float(ok.mean()), "collision_rate": float(out["collision"].mean()),
        "out_of_workspace_rate": float(out["out_of_workspace"].mean()),
        "nan_rate": float(out["nan"].mean()),
        "unfinished_rate": float(1 - out["ended"].mean()),
        "time_per_assembly_s": float(times.mean()) if ok.any() else None,
        "time_std_s": float(times.std()) if ok.any() else None,
        "failures_lateral_mm": (1000 * out["lateral_error"][fail]).round(2).tolist()[:10],
        "failures_depth_mm": (1000 * out["depth"][fail]).round(1).tolist()[:10],
        "wall_s_incl_compile": wall,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=1024)
    parser.add_argument("--steps", type=int, default=160)
    parser.add_argument("--tasks", nargs="+", default=["square", "round"])
    parser.add_argument("--experiments", type=int, nargs="+", default=[1, 2, 3, 4])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--insert-step", type=float, default=ExpertConfig.insert_step,
                        help="expert's largest tip translation per step while inserting, m")
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    print(f"device: {jax.devices()[0].device_kind}")
    rows = []
    for task in args.tasks:
        for e in args.experiments:
            row = run(task, e, args.trials, args.steps, args.seed, args.insert_step)
            rows.append(row)
            print(json.dumps(row), flush=True)
    print("\n| task | experiment | trials | success | collision | time per assembly (s) | std (s) |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        t = "-" if r["time_per_assembly_s"] is None else f"{r['time_per_assembly_s']:.2f}"
        s = "-" if r["time_std_s"] is None else f"{r['time_std_s']:.2f}"
        print(f"| {r['task']} | {r['experiment']} | {r['trials']} | {100*r['success_rate']:.1f}% | "
              f"{100*r['collision_rate']:.1f}% | {t} | {s} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
