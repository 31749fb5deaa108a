"""train.py end to end: bad flags, a smoke run on the real env, stop + resume = straight run."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from types import SimpleNamespace

import jax
import numpy as np
import pytest

from mjx_assembly import make_env
from mjx_assembly.commands import train
from mjx_assembly.eval.policies import load_run
from mjx_assembly.names import CHUNK_KEYS
from mjx_assembly.train.checkpoint import Checkpointer, restore_actor
from mjx_assembly.train.config import TrainConfig, preset
from mjx_assembly.train.trainer import make_train, seed_key
from synthetic_runs import pack_metrics

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# Small everything; kinematic backend unless a test says otherwise.
TINY = ["--backend", "kinematic", "--num-envs", "2", "--steps-per-chunk", "8", "--warmup-steps", "8",
        "--replay-capacity", "200", "--hidden-width", "16", "--batch-size", "8",
        "--updates-per-step", "1", "--total-episodes", "100000", "--checkpoint-every", "2",
        "--no-progress", "--no-tensorboard"]


def _run(args, cache=None, timeout=600, base_env=None):
    env = dict(os.environ if base_env is None else base_env)
    if cache:
        env.update(JAX_COMPILATION_CACHE_DIR=cache, JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0",
                   JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0")
    return subprocess.run([sys.executable, os.path.join(ROOT, "train.py"), *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


def _error_lines(stderr: str) -> list[str]:
    # mujoco prints optional-backend notices ("Failed to import warp") on import; not ours.
    return [l for l in stderr.splitlines() if l.strip() and "warp" not in l]


@pytest.mark.parametrize("args, name", [
    (["--algo", "ppo"], "--algo"),
    (["--num-envs", "0"], "--num-envs"),
    (["--num-envs", "many"], "--num-envs"),
    (["--tau", "2"], "--tau"),
    (["--experiment", "7"], "--experiment"),
    (["--env", "no_such_field=1"], "--env"),
    (["--frobnicate"], "--frobnicate"),
    (["--resume"], "--resume"),
    (["--max-seconds", "0"], "--max-seconds"),
    (["--snapshot-every", "-1"], "--snapshot-every"),
])
def test_bad_flag_exits_2_with_one_line(args, name, capsys):
    """In-process (a subprocess per case costs seconds of imports); the exit code is SystemExit's."""
    sys.path.insert(0, ROOT)

    with pytest.raises(SystemExit) as exit_info:
        train.resolve(args)
    assert exit_info.value.code == 2
    captured = capsys.readouterr()
    lines = _error_lines(captured.err)
    assert len(lines) == 1 and name in lines[0], captured.err
    assert "compiled" not in captured.out


def test_bad_flag_process_exit_code_and_help():
    proc = _run(["--num-envs", "0"], timeout=300)
    assert proc.returncode == 2, proc.stderr
    lines = _error_lines(proc.stderr)
    assert len(lines) == 1 and "--num-envs" in lines[0], proc.stderr
    assert "compiled" not in proc.stdout
    sys.path.insert(0, ROOT)

    text = train.build_parser().format_help()
    for flag in ("--algo", "--task", "--num-envs", "--total-episodes", "--seed", "--num-seeds", "--out",
                 "--resume", "--preset", "--experiment"):
        assert flag in text


def _restore(run_dir, step):
    with open(os.path.join(run_dir, "config.json")) as f:
        config = TrainConfig.from_dict(json.load(f)["config"])
    init, _ = make_train(config, make_env(config.env))
    ckpt = Checkpointer(os.path.join(run_dir, "checkpoints"), 1, 10)
    state, _, meta = ckpt.restore(jax.eval_shape(init, seed_key(config)), step)
    ckpt.close()
    return state, meta


# The resume tests' run, with the slow actor average on so that a resume must carry it too.
RESUMED = TINY + ["--algo", "maddpg", "--seed", "3", "--actor-average-rate", "0.05"]


def test_stop_and_resume_matches_straight_run(tmp_path, jax_cache):
    """Two chunks, then a row of a chunk that was never checkpointed (what a kill after chunk 3
    leaves with its checkpoint at 2), its metrics packed as the shipped policies' are
    (metrics.jsonl.gz), then --resume to chunk 4: the record is unpacked, the extra row is dropped,
    and the rows and the learner state equal those of a straight 4-chunk run bit for bit. The split run
    keeps actor snapshots every chunk through the resume: each is the evaluated actor (the slow
    average here) of the straight run's checkpoint of that chunk."""
    straight, split = str(tmp_path / "straight"), str(tmp_path / "split")
    for args in (["--out", straight, "--max-chunks", "4"],
                 ["--out", split, "--max-chunks", "2", "--snapshot-every", "1"]):
        proc = _run(RESUMED + args, jax_cache)
        assert proc.returncode == 0, proc.stderr[-3000:]
    with open(os.path.join(split, "metrics.jsonl")) as f:
        last = json.loads(f.readlines()[-1])
    with open(os.path.join(split, "metrics.jsonl"), "a") as f:
        f.write(json.dumps({**last, "chunk": 3}) + "\n")
    pack_metrics(split, split)  # as the shipped policies keep them
    proc = _run(["--out", split, "--resume", "--max-chunks", "4", "--no-progress", "--no-tensorboard"],
                jax_cache)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "resuming" in proc.stdout

    a, _ = _restore(straight, 4)
    b, _ = _restore(split, 4)
    jax.tree.map(lambda x, y: np.testing.assert_array_equal(np.asarray(x), np.asarray(y)), a, b)
    assert int(a.counters.chunks) == 4 and a.actor_average is not None

    def rows(d):
        with open(os.path.join(d, "metrics.jsonl")) as f:
            return [{k: v for k, v in json.loads(l).items() if k not in ("wall_time", "env_steps_per_sec")}
                    for l in f]

    assert [r["chunk"] for r in rows(split)] == [1, 2, 3, 4]
    assert not os.path.exists(os.path.join(split, "metrics.jsonl.gz"))
    assert rows(split) == rows(straight)

    snapshots = os.path.join(split, "snapshots")
    assert sorted(map(int, os.listdir(os.path.join(snapshots, "checkpoints")))) == [1, 2, 3, 4]
    for step in (2, 4):
        got, want = load_run(snapshots, step), load_run(straight, step)
        assert got.actor == want.actor == "average"
        jax.tree.map(np.testing.assert_array_equal, got.actor_params, want.actor_params)
    # Beside the average, the online actor of the same chunks: the straight run's actor/params.
    online = os.path.join(split, "snapshots_online")
    assert sorted(map(int, os.listdir(os.path.join(online, "checkpoints")))) == [1, 2, 3, 4]
    got = load_run(online, 4)
    assert got.actor == "online"
    jax.tree.map(lambda x, y: np.testing.assert_array_equal(x, np.asarray(y)), got.actor_params, a.actor.params)
    assert not all(np.array_equal(x, y) for x, y in zip(jax.tree.leaves(got.actor_params),
                                                       jax.tree.leaves(load_run(snapshots, 4).actor_params)))


@pytest.mark.parametrize("rate, kinds", [(0.0, {"snapshots": "online"}),
                                         (0.01, {"snapshots": "average", "snapshots_online": "online"})])
def test_snapshots_keep_the_evaluated_actor_and_with_an_average_the_online_one(tmp_path, rate, kinds):
    """Without a slow average the snapshots are the online actor alone; with one, the average
    (what eval.py evaluates) in snapshots/ and the online actor beside it, each marked as such."""
    config = preset("cpu_rl").replace(actor_average_rate=rate, snapshot_every=2)
    out = str(tmp_path / "run")
    snapshots = train.Snapshots(out, config, {"config": config.to_dict()})
    state = SimpleNamespace(actor=SimpleNamespace(params={"w": np.ones(3, np.float32)}),
                            actor_average={"w": np.full(3, 2.0, np.float32)} if rate else None)
    for chunk in (1, 2, 3):
        snapshots.save(chunk, state)
    snapshots.save(3, state, force=True)
    assert sorted(os.listdir(out)) == sorted(kinds)
    for name, actor in kinds.items():
        marker = json.load(open(os.path.join(out, name, "config.json")))["exported_from"]
        assert marker["actor"] == actor and marker["snapshot_every"] == 2
        assert sorted(map(int, os.listdir(os.path.join(out, name, "checkpoints")))) == [2, 3]
        params = restore_actor(os.path.join(out, name, "checkpoints"), 3, {"w": np.zeros(3, np.float32)},
                               allow_nonfinite=False, warn=print)
        np.testing.assert_array_equal(params["w"], 2.0 if actor == "average" else 1.0)


def test_max_seconds_stops_after_a_chunk_with_a_checkpoint(tmp_path, jax_cache):
    """A time budget shorter than one chunk ends the run after that chunk, checkpointed, exit 0."""
    out = str(tmp_path / "run")
    proc = _run(TINY + ["--seed", "4", "--out", out, "--max-seconds", "1e-3", "--max-chunks", "5"],
                jax_cache)
    assert proc.returncode == 0, proc.stderr[-3000:]
    with open(os.path.join(out, "metrics.jsonl")) as f:
        assert [json.loads(l)["chunk"] for l in f] == [1]
    assert os.listdir(os.path.join(out, "checkpoints")) == ["1"]
    # What a user sees: the compile line, and a last line that points at the evaluation.
    assert "compiling the training chunk" in proc.stdout and "Failed to import" not in proc.stdout
    assert proc.stdout.strip().splitlines()[-1].endswith(f"python eval.py --checkpoint {out}")


@pytest.mark.slow
def test_smoke_real_env_writes_checkpoints_and_metrics(tmp_path):
    """The real contact-physics env (backend mjx), 2 envs, 3 chunks. Slow: train.py compiles the
    MJX init and chunk in about 40 s on a 2-core CPU."""
    out = str(tmp_path / "mjx")
    args = [a for a in TINY if a not in ("--backend", "kinematic")]
    args[args.index("--steps-per-chunk") + 1] = "4"
    proc = _run(args + ["--backend", "mjx", "--max-episode-steps", "10", "--out", out, "--max-chunks", "3",
                        "--checkpoint-every", "1"])
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert os.path.exists(os.path.join(out, "config.json"))
    assert sorted(os.listdir(os.path.join(out, "checkpoints")))[-1] == "3"
    with open(os.path.join(out, "metrics.jsonl")) as f:
        rows = [json.loads(l) for l in f]
    assert [r["chunk"] for r in rows] == [1, 2, 3]
    for key in CHUNK_KEYS:
        assert key in rows[-1], key
    assert any(k.startswith("reward/") for k in rows[-1])
    assert rows[-1]["env_steps"] == 3 * 4 * 2
    assert rows[-1]["loss/critic_global"] is not None  # learning started after the 4-step warm-up


def test_env_flag_adds_to_the_preset_env_settings():
    _, config, _, _ = train.resolve(["--preset", "cpu_guided", "--env", "obs_relative_pose=True",
                                     "--env", "obs_joint_angles=False", "--out", "/tmp/unused"])
    assert config.env.obs_relative_pose is True and config.env.obs_joint_angles is False
    assert config.env.shaping_potential == 1.0   # kept from the preset
    # A field valid only with the preset's own settings (obs_relative_pose in cpu_guided).
    _, config, _, _ = train.resolve(["--preset", "cpu_guided", "--env", "obs_shared_relative_pose=true",
                                     "--out", "/tmp/unused"])
    assert config.env.obs_shared_relative_pose is True


def test_a_setting_given_twice_is_refused(capsys):
    """--task and --env task= name one field: one value per setting, or a clear refusal."""
    for args in (["--env", "task=round", "--task", "square"],
                 ["--env", "start_noise=0.1", "--env", "start_noise=0.2"]):
        with pytest.raises(SystemExit) as exit_info:
            train.resolve(args + ["--out", "/tmp/unused"])
        assert exit_info.value.code == 2
        lines = _error_lines(capsys.readouterr().err)
        assert len(lines) == 1 and "both set" in lines[0] and "give it once" in lines[0], lines
    _, config, _, _ = train.resolve(["--env", "task=round", "--preset", "cpu", "--out", "/tmp/unused"])
    assert config.env.task == "round"
    # --experiment is a bundle of hole-pose settings that --env refines, as the presets' are.
    _, config, _, _ = train.resolve(["--preset", "cpu", "--experiment", "4", "--env", "hole_tilt=0.3",
                                     "--out", "/tmp/unused"])
    assert config.env.hole_pos_range == (0.1, 0.1) and config.env.hole_tilt == 0.3
