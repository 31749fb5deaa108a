"""Train several variants of a preset in one process and print how far each got.

    python benchmarks/rl_sweep.py --preset cpu_rl --chunks 40 \
        --variant base --variant lr3e-4:actor_lr=3e-4 --variant pen:action_penalty=0.1

A variant is NAME or NAME:FIELD=VALUE,FIELD=VALUE with TrainConfig fields, or env.FIELD for EnvConfig
fields. Variants run one after another (each compiles once), for a fixed number of chunks or
seconds; every variant's metrics go to OUT/NAME.jsonl and the last lines print one row per variant
(noise-free success from the paper's start, curriculum difficulty, chunks and seconds to 90%).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import jax
import numpy as np

from mjx_assembly.training import build_env, chunk_row, make_train, preset, seed_key


def parse_variant(text: str) -> tuple[str, dict, dict]:
    name, _, rest = text.partition(":")
    fields, env = {}, {}
    for item in filter(None, rest.split(",")):
        key, value = item.split("=", 1)
        try:
            value = json.loads(value)
        except json.JSONDecodeError:
            pass
        if key.startswith("env."):
            env[key[4:]] = value
        else:
            fields[key] = value
    return name, fields, env


def run_variant(preset_name: str, fields: dict, env_fields: dict, chunks: int, seconds: float,
                out_path: str) -> dict:
    if env_fields:
        fields = {**fields, "env_overrides": tuple(env_fields.items())}
    config = preset(preset_name, **fields)
    env = build_env(config)
    init, run_chunk = make_train(config, env)
    t0 = time.time()
    state = jax.jit(init)(seed_key(config))
    compiled = jax.jit(run_chunk).lower(state).compile()
    compile_s = time.time() - t0
    start, rows = time.time(), []
    with open(out_path, "w") as f:
        for chunk in range(1, chunks + 1):
            state, metrics = compiled(state)
            row = {"chunk": chunk, "wall_time": time.time() - start, **chunk_row(metrics, config.num_envs)}
            rows.append(row)
            f.write(json.dumps(row) + "\n")
            if seconds and row["wall_time"] >= seconds:
                break

    def seeds(key):  # one value per seed, NaN for "no episode"
        out = []
        for r in rows:
            v = r.get(key)
            v = v if isinstance(v, list) else [v]
            out.append([np.nan if x is None else x for x in v])
        return np.asarray(out, float)

    greedy, difficulty = seeds("greedy_success_rate"), seeds("curriculum_difficulty")
    solved = []
    for s in range(greedy.shape[1]):
        hit = np.nonzero(greedy[:, s] >= 0.9)[0]
        solved.append(None if len(hit) == 0 else (int(hit[0]) + 1, round(rows[hit[0]]["wall_time"], 1)))
    last = lambda a: [None if np.isnan(x) else round(float(x), 2) for x in
                      [a[np.isfinite(a[:, s]), s][-1] if np.isfinite(a[:, s]).any() else np.nan
                       for s in range(a.shape[1])]]
    return {"compile_s": round(compile_s, 1), "chunks": len(rows), "seconds": round(rows[-1]["wall_time"], 1),
            "env_steps": rows[-1]["env_steps"], "greedy_last": last(greedy),
            "difficulty_last": last(difficulty) if difficulty.size and np.isfinite(difficulty).any() else None,
            "solved_at(chunk,s)": solved}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default="cpu_rl")
    p.add_argument("--variant", action="append", default=[])
    p.add_argument("--chunks", type=int, default=40)
    p.add_argument("--seconds", type=float, default=0.0, help="stop a variant after this much training")
    p.add_argument("--out", default="runs/sweep")
    args = p.parse_args()
    os.makedirs(args.out, exist_ok=True)
    results = {}
    for text in args.variant or ["base"]:
        name, fields, env_fields = parse_variant(text)
        results[name] = run_variant(args.preset, fields, env_fields, args.chunks, args.seconds,
                                    os.path.join(args.out, f"{name}.jsonl"))
        print(f"rl_sweep: {name} ({text}): {json.dumps(results[name])}", flush=True)
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
