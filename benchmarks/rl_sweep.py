"""Train several variants of a preset in one process and print how far each got.

    python benchmarks/rl_sweep.py --preset cpu_rl --chunks 40 \
        --variant base --variant lr3e-4:actor_lr=3e-4 --variant pen:action_penalty=0.1

A variant is NAME or NAME:SETTING=VALUE,SETTING=VALUE with any setting of the run config by name
(``env.FIELD`` for an EnvConfig field reads the same as ``FIELD``), and ``experiment=N`` for the hole
pose of experiment N (Sec 5.3), which settings after it in the variant may change. Variants run one
after another (each compiles once), for a fixed number of chunks or seconds; every variant is a run directory OUT/NAME (config.json, metrics.jsonl: plots and the
notebook read it) and the last lines print one row per variant
(noise-free success from the paper's start, curriculum difficulty, chunks and seconds to 90%).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import jax
import numpy as np

from mjx_assembly.commands.train import CONFIG_FLAGS
from mjx_assembly.env.assembly import make_env
from mjx_assembly.env.config import experiment_settings
from mjx_assembly.train.config import preset
from mjx_assembly.train.trainer import LEVEL_SUCCESS, chunk_row, make_train, seed_key
from mjx_assembly.viz.plots import load_run, solved_at


def parse_variant(text: str) -> tuple[str, dict]:
    name, _, rest = text.partition(":")
    settings = {}
    for item in filter(None, rest.split(",")):
        key, value = item.split("=", 1)
        try:
            value = json.loads(value)
        except json.JSONDecodeError:
            pass
        if key == "experiment":
            settings.update(experiment_settings(int(value)))
        else:
            settings[key.removeprefix("env.")] = tuple(value) if isinstance(value, list) else value
    return name, settings


def run_variant(preset_name: str, settings: dict, chunks: int, seconds: float, run_dir: str) -> dict:
    config = preset(preset_name, **settings)
    env = make_env(config.env)
    init, run_chunk = make_train(config, env)
    t0 = time.time()
    state = jax.jit(init, compiler_options=env.compiler_options)(seed_key(config))
    compiled = jax.jit(run_chunk, compiler_options=env.compiler_options).lower(state).compile()
    compile_s = time.time() - t0
    os.makedirs(run_dir, exist_ok=True)
    with open(os.path.join(run_dir, "config.json"), "w") as f:
        json.dump({"preset": preset_name, "config": config.to_dict()}, f, indent=1)
    start = time.time()
    with open(os.path.join(run_dir, "metrics.jsonl"), "w") as f:
        for chunk in range(1, chunks + 1):
            state, metrics = compiled(state)
            row = {"chunk": chunk, "wall_time": time.time() - start, **chunk_row(metrics, config.num_envs)}
            f.write(json.dumps(row) + "\n")
            if seconds and row["wall_time"] >= seconds:
                break

    run = load_run(run_dir)

    def last_finite(key: str) -> list[float | None] | None:
        if key not in run.metrics:
            return None
        return [round(float(v[np.isfinite(v)][-1]), 2) if np.isfinite(v).any() else None
                for v in run.metrics[key]]

    def tail_mean(key: str) -> float | None:
        v = run.metrics[key][0] if key in run.metrics else np.array([np.nan])
        v = v[len(v) * 3 // 4:]
        return round(float(np.nanmean(v)), 3) if np.isfinite(v).any() else None

    return {"compile_s": round(compile_s, 1), "chunks": int(run.metrics["chunk"][0, -1]),
            "difficulty_last_quarter": tail_mean("curriculum_difficulty"),
            "difficulty_max": round(float(np.nanmax(run.metrics["curriculum_difficulty"][0])), 2)
            if "curriculum_difficulty" in run.metrics else None,
            "greedy_last_quarter": tail_mean("greedy_success_rate"),
            "level_success_last_quarter": {k.split("/", 1)[1]: tail_mean(k) for k in sorted(run.metrics)
                                           if k.startswith(LEVEL_SUCCESS + "/")},
            "seconds": round(float(run.metrics["wall_time"][0, -1]), 1),
            "env_steps": int(run.metrics["env_steps"][0, -1]),
            "greedy_last": last_finite("greedy_success_rate"),
            "difficulty_last": last_finite("curriculum_difficulty"),
            "solved_at(chunk,s)": [None if hit is None else (int(hit["chunk"]), round(hit["wall_time"], 1))
                                   for hit in solved_at(run)]}


def train_flags(text: str) -> list[str]:
    """A variant as train.py flags: ``--experiment N``, ``--setting-name VALUE``, and ``--env
    FIELD=VALUE`` for an env field without a flag of its own."""
    _, _, rest = text.partition(":")
    flags = []
    for item in filter(None, rest.split(",")):
        key, value = item.split("=", 1)
        key, flag = key.removeprefix("env."), "--" + key.removeprefix("env.").replace("_", "-")
        if key == "experiment":
            flags += ["--experiment", value]
        elif flag in CONFIG_FLAGS:
            flags += [flag, value.lower() if value in ("true", "false", "True", "False") else value.strip('"')]
        else:
            flags += ["--env", f"{key}={value}"]
    return flags


def best_variant(out: str) -> tuple[str, dict]:
    """The variant of a sweep (OUT/NAME/result.json) that ends at the highest difficulty (last quarter's mean),
    noise-free success from the paper's start breaking ties."""
    summary = {}
    for name in sorted(os.listdir(out)):
        path = os.path.join(out, name, "result.json")
        if os.path.exists(path):
            with open(path) as f:
                summary[name] = json.load(f)
    key = lambda item: (item[1].get("difficulty_last_quarter") or 0.0,
                        item[1].get("greedy_last_quarter") or 0.0)
    return max(summary.items(), key=key)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default="cpu_rl")
    p.add_argument("--variant", action="append", default=[])
    p.add_argument("--chunks", type=int, default=40)
    p.add_argument("--seconds", type=float, default=0.0, help="stop a variant after this much training")
    p.add_argument("--out", default="runs/sweep")
    p.add_argument("--flags", metavar="VARIANT", help="print VARIANT as train.py flags and exit")
    p.add_argument("--best", action="store_true", help="print the spec of OUT's best variant")
    args = p.parse_args()
    if args.flags is not None:
        print(" ".join(train_flags(args.flags)))
        return
    if args.best:
        name, result = best_variant(args.out)
        print(result["spec"])
        return
    os.makedirs(args.out, exist_ok=True)
    results = {}
    for text in args.variant or ["base"]:
        name, settings = parse_variant(text)
        results[name] = {"spec": text, **run_variant(args.preset, settings, args.chunks, args.seconds,
                                                     os.path.join(args.out, name))}
        # One file per variant: several sweep processes may share OUT.
        with open(os.path.join(args.out, name, "result.json"), "w") as f:
            json.dump(results[name], f, indent=1)
        print(f"rl_sweep: {name} ({text}): {json.dumps(results[name])}", flush=True)
    with open(os.path.join(args.out, "summary.json"), "w") as f:
        json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
