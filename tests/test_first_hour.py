"""What a new user sees: clean output, compile and progress lines, help generated from
the config docstrings, a TensorBoard note, and a default CPU run that assembles."""

from __future__ import annotations

import io
import json
import os
import re
import subprocess
import sys

import pytest

import xla_levels
from mjx_assembly import console, make_env
from mjx_assembly._quiet import quiet_mjx_import
from mjx_assembly.agents.config import AgentConfig
from mjx_assembly.cli_fields import attribute_docstrings
from mjx_assembly.commands import train
from mjx_assembly.console import Ticker
from mjx_assembly.eval import rollout
from mjx_assembly.eval.config import EvalConfig
from mjx_assembly.eval.policies import expert_policy
from mjx_assembly.train.config import (DEFAULT_CPU_OVERRIDES, DEFAULT_CPU_PRESET, DEFAULT_GPU_OVERRIDES,
                                       DEFAULT_GPU_PRESET, preset)
from mjx_assembly.train.first_run import outcome_line
from mjx_assembly.train.logs import MetricsWriter

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def _run(args: list[str], timeout: int = 300, base_env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout, env={**(base_env or os.environ), "PYTHONPATH": ROOT})


# --- clean output ------------------------------------------------------------------------------

ENTRY_POINTS = [
    ["train.py", "--help"],
    ["eval.py", "--help"],
    ["-m", "mjx_assembly.eval.export", "--help"],
    ["-m", "mjx_assembly.viz.plots", "--help"],
    ["-m", "mjx_assembly.env.scene", "--help"],
    ["benchmarks/env_throughput.py", "--help"],
    ["-c", "from mjx_assembly import make_env; import mujoco.mjx"],
]


@pytest.mark.parametrize("args", ENTRY_POINTS, ids=lambda a: " ".join(a)[:40])
def test_entry_points_print_no_warp_notice(args):
    proc = _run(args)
    assert proc.returncode == 0, proc.stderr[-2000:]
    for stream in (proc.stdout, proc.stderr):
        assert "Failed to import" not in stream and "warp" not in stream.lower(), stream[:2000]


def test_quiet_import_drops_only_the_warp_notices(capsys):
    with quiet_mjx_import():
        print("Failed to import warp: No module named 'warp'")
        print("Failed to import mujoco_warp: No module named 'warp'")
        print("something else")
    assert capsys.readouterr().out == "something else\n"


# --- compile line and progress ----------------------------------------------------------------

def test_ticker_writes_start_and_done_lines_off_a_terminal():
    stream = io.StringIO()
    with Ticker("compiling x", stream=stream) as ticker:
        pass
    lines = stream.getvalue().splitlines()
    assert lines[0] == "compiling x ..." and re.fullmatch(r"compiling x: done in \d+\.\d s", lines[1])
    assert "\r" not in stream.getvalue() and ticker.elapsed >= 0


def test_rollout_progress_counts_every_step_once(monkeypatch):
    """The expert on the kinematic toy: the bar reaches its total although trials end early, and
    the compile line comes first."""
    seen = []

    class Recorder(console.RolloutProgress):
        def update(self, steps):
            seen.append(steps)
            super().update(steps)

    monkeypatch.setattr(rollout, "RolloutProgress", Recorder)
    env = make_env(task="square", backend="kinematic", max_episode_steps=150)
    config = EvalConfig(trials=3, batch_trials=2, chunk_steps=40)
    out = io.StringIO()
    monkeypatch.setattr(sys, "stdout", out)
    records = rollout.evaluate_policy(env, expert_policy(env), config, progress="expert")
    assert records["success"].shape == (3,)
    assert sum(seen) == 2 * 160  # two batches of ceil(150 / 40) = 4 scans of 40 steps
    assert out.getvalue().startswith("expert: compiling the rollout ...\n")


# --- train.py --help -----------------------------------------------------------------------------

OLD_FLAGS = ("--algo --task --backend --experiment --num-envs --total-episodes --seed --num-seeds "
             "--max-episode-steps --batch-size --updates-per-step --hidden-width --actor-lr --critic-lr "
             "--gamma --tau --exploration-noise --exploration-noise-min --greedy-fraction --noise-type "
             "--warmup-steps --replay-capacity --twin-critics --target-noise --policy-delay --n-step "
             "--expert-fraction --expert-noise --expert-align-position --expert-align-angle --bc-weight "
             "--bc-anneal-steps --bc-q-filter --bc-q-normalize --steps-per-chunk --checkpoint-every "
             "--keep-checkpoints").split()


def test_help_is_generated_from_the_config_docstrings():
    docs = attribute_docstrings(AgentConfig)
    assert set(train.CONFIG_FLAGS) | {"--experiment"} >= set(OLD_FLAGS)
    tau = train.CONFIG_FLAGS["--tau"]
    assert tau.field == "tau" and tau.type is float and tau.help == " ".join(docs["tau"].split())
    assert train.CONFIG_FLAGS["--algo"].choices == ("dmddpg", "maddpg", "ddpg")
    assert train.CONFIG_FLAGS["--task"].choices == ("square", "round")
    assert train.EXPERIMENTS == (1, 2, 3, 4, 5)
    # A reference to another field reads as its flag, across the parts of the config too.
    assert "--exploration-noise" in train.CONFIG_FLAGS["--exploration-noise-min"].help
    assert "--expert-fraction" in train.CONFIG_FLAGS["--bc-weight"].help
    text = " ".join(train.build_parser().format_help().split())
    assert "from the preset" not in text and "(default 0" not in text and ".;" not in text
    assert text.count("preset's value") == 1


# --- TensorBoard --------------------------------------------------------------------------------

def test_metrics_writer_notes_a_missing_tensorboardx(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "tensorboardX", None)  # import fails as if not installed
    writer = MetricsWriter(str(tmp_path))
    writer.close()
    assert 'pip install -e ".[tensorboard]"' in writer.note
    writer = MetricsWriter(str(tmp_path), tensorboard=False)
    writer.close()
    assert writer.note is None


# --- the default CPU run -------------------------------------------------------------------------

def _greedy_rows(rates_counts):
    return [{"chunk": i + 1, "greedy_success_rate": r, "greedy_episodes_this_chunk": n}
            for i, (r, n) in enumerate(rates_counts)]


def test_outcome_line_pools_the_noise_free_episodes_of_recent_chunks():
    rows = _greedy_rows([(0.0, 2)] * 5 + [(None, 0), (1.0, 2)] * 5)  # the last 10: 5 x 2 episodes, all
    line = outcome_line(rows, "runs/x", expected="expected on the toy: 100%")
    assert "noise-free success 100% over the last 10 chunks (10 episodes" in line
    assert "expected" in line and line.endswith("python eval.py --checkpoint runs/x")
    line = outcome_line(_greedy_rows([([0.5, None], [2, 0]), ([1.0, 0.0], [2, 2])]), "r")
    assert "noise-free success 50% over the last 2 chunks (6 episodes" in line and "expected" not in line
    line = outcome_line([{"chunk": 1, "success_rate": 0.0}], "r")
    assert "not measured" in line


def test_default_cpu_run_is_the_guided_preset_with_its_budget(capsys):
    _, config, name, _ = train.resolve(["--out", "/tmp/unused", "--seed", "3"])
    assert name == DEFAULT_CPU_PRESET == "cpu_guided"
    assert config == preset("cpu_guided", seed=3, **DEFAULT_CPU_OVERRIDES)
    assert config.greedy_fraction > 0 and config.expert_fraction > 0
    out = capsys.readouterr().out
    assert "expert-guided 'cpu_guided'" in out
    assert "--preset cpu_guided --total-episodes=400 --greedy-fraction=0.125 --out /tmp/unused --seed 3" in out
    _, config, _, _ = train.resolve(["--out", "/tmp/unused", "--total-episodes", "7"])
    assert config.total_episodes == 7  # a given flag still wins


def test_default_gpu_run_is_the_reward_only_preset_on_mjx(capsys, monkeypatch):
    """With a GPU, ``python train.py`` trains from reward alone on MJX contact physics (issue 14
    goal 8), and says which preset and budget it chose and how to run the paper's settings."""
    monkeypatch.setattr(train, "_has_gpu", lambda: True)
    _, config, name, _ = train.resolve(["--out", "/tmp/unused", "--task", "round"])
    assert name == DEFAULT_GPU_PRESET == "gpu_rl"
    assert config == preset("gpu_rl", task="round", **DEFAULT_GPU_OVERRIDES)
    assert config.expert_fraction == 0 and config.agent.bc_weight == 0 and config.env.backend == "mjx"
    assert config.greedy_fraction > 0 and config.env.start_curriculum
    out = capsys.readouterr().out
    assert "GPU found: running the reward-only 'gpu_rl' preset" in out
    assert ("--preset gpu_rl --total-episodes=300000 --checkpoint-every=100 --out /tmp/unused "
            "--task round") in out
    assert "python train.py --preset paper --out /tmp/unused --task round" in out
    _, config, name, _ = train.resolve(["--out", "/tmp/unused", "--preset", "paper"])
    assert name == "paper" and config == preset("paper")  # a named preset wins on a GPU too


@pytest.mark.slow
def test_python_train_py_on_a_cpu_assembles(tmp_path):
    """`python train.py` as a new user runs it (no preset, no flags but --out): within minutes its
    noise-free actor assembles, and its last line says so; eval.py's deterministic trials agree.
    About 2 minutes on a 2-core CPU, 1.5 more for the evaluation.

    It is also the guard of the guided levers (``cpu_guided``: expert guidance and Cartesian
    actions): the *deterministic* actor (observations only, no expert at test time) assembles from
    the paper's start pose without leaving the workspace or touching a wall (the toy's rigid wall
    test). With joint actions the same budget never entered the hole (0/32, hovering at the
    stand-off; benchmarks/LEVERS_CPU.md), so a regression in a lever shows here."""
    out = str(tmp_path / "first")
    proc = _run(["train.py", "--out", out, "--no-progress"], timeout=900, base_env=xla_levels.run_bound_env())
    assert proc.returncode == 0, proc.stderr[-3000:]
    lines = proc.stdout.strip().splitlines()
    assert "compiling the training chunk" in proc.stdout
    match = re.search(r"noise-free success (\d+)% over the last", lines[-1])
    assert match and int(match[1]) >= 90, lines[-1]
    assert "expected" in lines[-1] and f"python eval.py --checkpoint {out}" in lines[-1]
    proc = _run(["eval.py", "--checkpoint", out, "--trials", "32", "--out", str(tmp_path / "eval")])
    assert proc.returncode == 0, proc.stderr[-3000:]
    with open(tmp_path / "eval" / "eval.json") as f:
        summary = json.load(f)["results"][0]["summary"]
    assert summary["out_of_workspace_rate"] == 0.0 and summary["collision_rate"] == 0.0, summary
    assert summary["success_rate"] >= 0.9, summary

