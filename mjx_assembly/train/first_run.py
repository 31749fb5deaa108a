"""What train.py says around a run: the start-up line of the default run and the closing line
that tells what the noise-free actor reached and how to check it.

The first run of a new user is ``python train.py`` with no preset; its start-up line names the
preset and budget it chose for the machine (``train.config.DEFAULT_CPU_PRESET`` without a GPU,
``DEFAULT_GPU_PRESET`` with one), and its last line must not leave a success rate of the noisy
training envs to be read as the policy failing.
"""

from __future__ import annotations

import shlex
from typing import Any

from mjx_assembly.train.config import (DEFAULT_CPU_EXPECTED, DEFAULT_CPU_OVERRIDES, DEFAULT_CPU_PRESET,
                                       DEFAULT_GPU_EXPECTED, DEFAULT_GPU_OVERRIDES, DEFAULT_GPU_PRESET)

# Noise-free episodes end only every other chunk or so with a few greedy envs: pool a window.
GREEDY_WINDOW = 10


def default_run(gpu: bool) -> tuple[str, dict[str, Any], str]:
    """What ``python train.py`` with no preset runs on this kind of machine: (preset, the
    settings it changes from that preset, the outcome measured for it)."""
    if gpu:
        return DEFAULT_GPU_PRESET, DEFAULT_GPU_OVERRIDES, DEFAULT_GPU_EXPECTED
    return DEFAULT_CPU_PRESET, DEFAULT_CPU_OVERRIDES, DEFAULT_CPU_EXPECTED


def default_flags(gpu: bool = False) -> list[str]:
    """The flags that make ``python train.py --preset X ...`` the default run."""
    return [f"--{k.replace('_', '-')}={v}" for k, v in default_run(gpu)[1].items()]


def startup_line(user_args: list[str], gpu: bool = False) -> str:
    """The note printed when ``python train.py`` picks its preset for the machine."""
    rest = "".join(f" {shlex.quote(a)}" for a in user_args)
    name = default_run(gpu)[0]
    same = f"python train.py --preset {name} {' '.join(default_flags(gpu))}{rest}"
    if gpu:
        return (f"train.py: GPU found: running the reward-only '{name}' preset (MJX contact "
                f"physics, no scripted expert anywhere, a start-state curriculum) with a first-run "
                f"budget, 5-8 minutes on one H200 or H100 (compile included). The same run: {same}\n"
                f"    The paper's run (Table 3's settings; from reward alone it did not learn "
                f"here): python train.py --preset paper{rest}")
    return (f"train.py: no GPU found: running the expert-guided '{name}' preset "
            f"(kinematic toy env; a scripted expert drives a quarter of the envs and the actor also "
            f"clones its actions; not the paper's reward-only method) with a first-run budget, "
            f"1-3 minutes on a 2-core CPU. The same run: {same}\n"
            f"    The paper's run, on a GPU machine: python train.py --preset paper{rest}")


def _pool(rows: list[dict], rate_key: str, count_key: str) -> tuple[float | None, int]:
    """Success over the episodes that ended in ``rows`` (all seeds pooled): (rate, episodes)."""
    successes = episodes = 0.0
    for row in rows:
        rates, counts = row.get(rate_key), row.get(count_key)
        if not isinstance(rates, list):
            rates, counts = [rates], [counts]
        for rate, count in zip(rates, counts):
            if rate is not None and count:
                successes += rate * count
                episodes += count
    return (successes / episodes if episodes else None), int(episodes)


def greedy_success(rows: list[dict], window: int = GREEDY_WINDOW) -> tuple[float | None, int, int]:
    """Noise-free success over the last ``window`` chunks: (rate or None, episodes, chunks)."""
    recent = rows[-window:]
    rate, episodes = _pool(recent, "greedy_success_rate", "greedy_episodes_this_chunk")
    return rate, episodes, len(recent)


def outcome_line(rows: list[dict], run_dir: str, expected: str | None = None) -> str:
    """The closing line: the noise-free actor's success while training (if logged), what was
    measured for this run (``expected``: the default run's), and the command that evaluates the
    checkpoint."""
    if rows and "greedy_success_rate" in rows[-1]:
        rate, episodes, chunks = greedy_success(rows)
        if rate is None:
            reached = (f"no noise-free episode ended in the last {chunks} chunks, so no noise-free "
                       "success yet")
        else:
            reached = (f"noise-free success {rate:.0%} over the last {chunks} chunks "
                       f"({episodes} episodes of the envs without exploration noise)")
    else:
        reached = ("the noise-free actor was not measured while training (--greedy-fraction 0); "
                   "the success rate above is that of envs with exploration noise")
    if expected:
        reached += f"; {expected}"
    return (f"train.py: {reached}. Evaluate the actor (deterministic trials): "
            f"python eval.py --checkpoint {shlex.quote(run_dir)}")
