"""Data-parallel scaling: env steps/s and updates/s on 1, 2, 4, 8 devices, sharded path.

    python benchmarks/scaling.py                                   # GPU: gpu preset, 4096 envs/device
    python benchmarks/scaling.py --mode strong --envs 8192          # fixed global envs and batch
    XLA_FLAGS=--xla_force_host_platform_device_count=2 JAX_PLATFORMS=cpu \\
        python benchmarks/scaling.py --backend kinematic --preset cpu --envs 16 --batch 64 --repeats 2

Every row runs ``mjx_assembly.train.distributed.make_sharded_train`` on a mesh of the first N devices
(N = 1, 2, 4, 8 up to what is present, or --devices), past warm-up, so each vector step also runs
``updates_per_step`` gradient updates. Modes:

* weak (default): ``--envs`` and ``--batch`` are *per device*, so the global envs and the global
  batch grow with N. Ideal: env steps/s and update samples/s (updates/s x global batch) both grow
  N-fold while updates/s stays flat. Efficiency = throughput(N) / (N x throughput(1)).
* strong: ``--envs`` and ``--batch`` are global. Ideal: the chunk time falls N-fold.
  Efficiency = throughput(N) / (N x throughput(1)) as well (env steps/s and updates/s).

Times exclude compilation (reported separately). Prints a markdown table for benchmarks/RESULTS.md.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jax  # noqa: E402

from mjx_assembly.train import distributed as D  # noqa: E402
from mjx_assembly.train.config import preset  # noqa: E402
from mjx_assembly.env.assembly import make_env  # noqa: E402


def measure(config, env, num_devices: int, repeats: int) -> dict:
    dist = D.make_sharded_train(config, env, D.make_mesh(num_devices), donate=True)
    state = dist.init(jax.random.PRNGKey(0))
    t = time.time()
    compiled = dist.run_chunk.lower(state).compile()
    compile_s = time.time() - t
    state, _ = compiled(state)  # warm, and past warm-up (warmup_steps is 0 here)
    jax.block_until_ready(state)
    t = time.time()
    for _ in range(repeats):
        state, metrics = compiled(state)
    jax.block_until_ready((state, metrics))
    dt = (time.time() - t) / repeats
    steps = config.steps_per_chunk
    return {"devices": num_devices, "num_envs": config.num_envs, "batch_size": config.batch_size,
            "compile_s": compile_s, "chunk_s": dt,
            "env_steps_per_s": steps * config.num_envs / dt,
            "updates_per_s": steps * config.updates_per_step / dt,
            "update_samples_per_s": steps * config.updates_per_step * config.batch_size / dt}


def main() -> None:
    on_gpu = jax.default_backend() in ("gpu", "cuda", "rocm")
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default="gpu" if on_gpu else "cpu", help="training preset (gpu|paper|cpu)")
    p.add_argument("--algo", default="dmddpg", choices=("dmddpg", "maddpg", "ddpg"))
    p.add_argument("--backend", default=None, choices=("mjx", "kinematic"), help="default: the preset's")
    p.add_argument("--mode", default="weak", choices=("weak", "strong"))
    p.add_argument("--envs", type=int, default=None,
                   help="envs per device (weak) or in all (strong); default: the preset's num_envs")
    p.add_argument("--batch", type=int, default=None,
                   help="batch per device (weak) or global (strong); default: the preset's batch_size")
    p.add_argument("--devices", type=int, nargs="+", default=None,
                   help="device counts to run (default: 1, 2, 4, 8 up to the devices present)")
    p.add_argument("--steps-per-chunk", type=int, default=50)
    p.add_argument("--repeats", type=int, default=3, help="timed chunks per row")
    p.add_argument("--json", default=None, help="also write the rows to this JSON file")
    args = p.parse_args()

    available = jax.device_count()
    counts = args.devices or [n for n in (1, 2, 4, 8) if n <= available]
    if any(n > available for n in counts):
        p.error(f"--devices {counts}: only {available} device(s)")
    base = preset(args.preset, algo=args.algo, **({"backend": args.backend} if args.backend else {}))
    envs = args.envs or base.num_envs
    batch = args.batch or base.batch_size
    env = make_env(base.env)
    rows = []
    for n in counts:
        scale = n if args.mode == "weak" else 1
        config = base.replace(num_envs=envs * scale, batch_size=batch * scale, warmup_steps=0,
                              steps_per_chunk=args.steps_per_chunk, total_episodes=10**9,
                              replay_capacity=max(base.replay_capacity // base.num_envs, 2 * args.steps_per_chunk)
                              * envs * scale)
        row = measure(config, env, n, args.repeats)
        rows.append(row)
        print(f"# {n} device(s): {row['env_steps_per_s']:.0f} env steps/s, {row['updates_per_s']:.1f} "
              f"updates/s (compile {row['compile_s']:.1f} s)", file=sys.stderr, flush=True)

    one = rows[0] if rows[0]["devices"] == 1 else None
    dev = jax.devices()[0]
    print(f"\n{args.mode} scaling, {args.algo}, preset {args.preset} ({base.env.backend}), "
          f"{jax.device_count()} x {dev.device_kind} ({jax.default_backend()}), jax {jax.__version__}; "
          f"{'per device' if args.mode == 'weak' else 'global'}: {envs} envs, batch {batch}, "
          f"{base.updates_per_step} updates per vector step, {args.steps_per_chunk} steps per chunk\n")
    print("| devices | envs | global batch | env steps/s | updates/s | update samples/s | "
          "env-step eff. | update eff. | chunk s | compile s |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        if one:
            n = r["devices"]
            eff_env = r["env_steps_per_s"] / (n * one["env_steps_per_s"])
            key = "update_samples_per_s" if args.mode == "weak" else "updates_per_s"
            eff_upd = r[key] / (n * one[key])
            effs = f"{100 * eff_env:.0f}% | {100 * eff_upd:.0f}%"
        else:
            effs = "- | -"
        print(f"| {r['devices']} | {r['num_envs']} | {r['batch_size']} | {r['env_steps_per_s']:.0f} | "
              f"{r['updates_per_s']:.1f} | {r['update_samples_per_s']:.0f} | {effs} | "
              f"{r['chunk_s']:.3f} | {r['compile_s']:.1f} |")
    print("\nUpdate eff.: weak mode on update samples/s (updates/s x global batch), strong mode on "
          "updates/s. On fake CPU devices (XLA_FLAGS) all 'devices' share the same cores: the table "
          "checks the path, not the scaling.")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)


if __name__ == "__main__":
    main()
