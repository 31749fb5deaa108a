"""``python train.py --preset cpu_rl`` learns from its reward alone, at the size of a CI run.

Ten chunks reach only the curriculum's first rungs (starts on the hole axis, in the bore or at the
entrance), so this guards the update, not the assembly from the paper's start
(benchmarks/LEVERS_CPU.md measures that over 200-240 chunks). Measured on the 2-core CPU with this
command (session 32, the preset with its refined joint step and axial unit): the chunk success
rates of chunks 2-10 averaged 68% (seed 0; 52% / 54% / 51% for seeds 0-2 before those two), and the
difficulty (one step is 0.025) rose from chunk 2 on, to 0.15 at chunk 10; the same run with
``--actor-lr 1e-9`` (an update that does not move the actor) succeeded in 33% of the random warm-up
chunk's episodes, in none after it, and never raised the difficulty.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

import xla_levels
from test_train_cli import _run


@pytest.mark.slow
def test_cpu_rl_learns_the_first_rung_from_reward_alone(tmp_path):
    out = str(tmp_path / "rl")
    proc = _run(["--preset", "cpu_rl", "--max-chunks", "10", "--out", out, "--no-progress",
                 "--no-tensorboard"], timeout=900, base_env=xla_levels.run_bound_env())
    assert proc.returncode == 0, proc.stderr[-3000:]
    with open(os.path.join(out, "config.json")) as f:
        config = json.load(f)["config"]
    assert config["expert_fraction"] == 0 and config["agent"]["bc_weight"] == 0
    with open(os.path.join(out, "metrics.jsonl")) as f:
        rows = [json.loads(line) for line in f]
    assert [r["chunk"] for r in rows] == list(range(1, 11))
    # Chunk 1 is the random warm-up (33-40% success in the bore); the rest are the learner's.
    learnt = [r["success_rate"] for r in rows[1:] if r["success_rate"] is not None]
    assert len(learnt) >= 5 and np.mean(learnt) >= 0.35, learnt
    step = config["curriculum_step"]
    assert max(r["curriculum_difficulty"] for r in rows) >= step - 1e-6
