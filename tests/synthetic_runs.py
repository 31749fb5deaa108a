"""Fake train.py run directories for the plotting and notebook tests: curves that rise like a
learning run, written in train.py's metrics.jsonl format without training anything; and the packed
form of a run's metrics that the shipped policies keep."""

from __future__ import annotations

import gzip
import json
import os
import shutil

import numpy as np

from mjx_assembly.names import REWARD_TERMS
from mjx_assembly.train.logs import METRICS_FILE, PACKED_METRICS_FILE


def synthetic_run(path: str, algo: str = "dmddpg", task: str = "square", num_seeds: int = 1,
                  chunks: int = 30, episodes_per_chunk: int = 50, seed: int = 0,
                  speed: float = 1.0) -> str:
    """Write a fake run directory (config.json + metrics.jsonl with train.py's keys); returns
    ``path``. ``speed`` scales how fast its curves rise."""
    rng = np.random.default_rng(seed)
    os.makedirs(path, exist_ok=True)
    with open(os.path.join(path, "config.json"), "w") as f:
        json.dump({"preset": "synthetic", "config": {"agent": {"algo": algo}, "env": {"task": task},
                                                  "num_seeds": num_seeds}}, f)
    # Per-seed progress with a little seed-to-seed variation.
    rates = speed * (1.0 + 0.2 * rng.standard_normal(num_seeds)) / max(chunks / 4, 1)
    return_sum = np.zeros(num_seeds)
    rows = []
    for c in range(1, chunks + 1):
        progress = 1.0 - np.exp(-rates * c)
        n_ep = np.maximum(1, episodes_per_chunk + rng.integers(-5, 6, num_seeds))
        mean_return = -100.0 + 300.0 * progress + 10.0 * rng.standard_normal(num_seeds)
        episodes = (np.zeros(num_seeds) if c == 1 else np.asarray(rows[-1]["_episodes"])) + n_ep
        return_sum += mean_return * n_ep
        success = np.clip(progress + 0.05 * rng.standard_normal(num_seeds), 0, 1)
        row = {
            "chunk": c,
            "_episodes": episodes.tolist(),
            "episodes": episodes,
            "env_steps": episodes * 80,
            "wall_time": 2.0 * c,
            "env_steps_per_sec": 1000.0,
            "mean_episode_return": mean_return,
            "cumulative_average_return": return_sum / episodes,
            "success_rate": success,
            "collision_rate": np.clip(0.3 * (1 - progress), 0, 1),
            "out_of_workspace_rate": np.clip(0.5 * (1 - progress), 0, 1),
            "episode_length": 200.0 - 120.0 * progress,
            "loss/critic_global": 10.0 * np.exp(-0.1 * c) + rng.random(num_seeds),
            "loss/critic_local": 1.0 * np.exp(-0.1 * c) + 0.1 * rng.random(num_seeds),
            "loss/actor": -mean_return / 10.0,
            "q/mean": mean_return / 10.0,
        }
        for term in REWARD_TERMS:
            row[f"reward/{term}"] = progress * rng.uniform(0.5, 1.5) - (0.2 if term == "R_theta" else 0.0)
        rows.append(row)
    with open(os.path.join(path, METRICS_FILE), "w") as f:
        for row in rows:
            out = {}
            for k, v in row.items():
                if k == "_episodes":
                    continue
                v = np.asarray(v)
                if k == "chunk" or k == "wall_time" or k == "env_steps_per_sec":
                    out[k] = v.item() if v.ndim == 0 else float(v.ravel()[0])
                elif num_seeds == 1:
                    out[k] = int(v.ravel()[0]) if k in ("episodes", "env_steps") else float(v.ravel()[0])
                else:
                    out[k] = [int(x) for x in v] if k in ("episodes", "env_steps") else [float(x) for x in v]
            if out["chunk"] == 1:  # like train.py: no update yet in the first chunk, losses null
                for k in ("loss/critic_global", "loss/critic_local", "loss/actor", "q/mean"):
                    out[k] = None if num_seeds == 1 else [None] * num_seeds
            f.write(json.dumps(out) + "\n")
    return path


def pack_metrics(run_dir: str, dest: str) -> None:
    """Write ``run_dir/metrics.jsonl`` gzipped as ``dest/metrics.jsonl.gz``, the form the shipped
    policies keep; packed in place (``dest`` is ``run_dir``) the plain file goes."""
    os.makedirs(dest, exist_ok=True)
    plain = os.path.join(run_dir, METRICS_FILE)
    with open(plain, "rb") as f, gzip.open(os.path.join(dest, PACKED_METRICS_FILE), "wb") as g:
        shutil.copyfileobj(f, g)
    if os.path.samefile(run_dir, dest):
        os.remove(plain)
