"""Data-parallel training on CPU with 2 fake host devices.

Multi-device checks run in subprocesses with XLA_FLAGS=--xla_force_host_platform_device_count=2, so
the flag never reaches this pytest process (whose JAX may already be initialised with 1 device) or
other test modules. Cheap checks (the env-axis mapping, the error messages) run in-process.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from typing import NamedTuple

import jax
import jax.numpy as jnp
import pytest

from fake_env import FakeEnv
from mjx_assembly.commands import train
from mjx_assembly.train import distributed as D
from mjx_assembly.train.config import TrainConfig
from mjx_assembly.train.trainer import make_train

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TESTS = os.path.join(ROOT, "tests")


def _subprocess_env(devices: int = 2) -> dict:
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + f" --xla_force_host_platform_device_count={devices}").strip()
    env["JAX_PLATFORMS"] = "cpu"
    env["PYTHONPATH"] = os.pathsep.join([TESTS, ROOT, env.get("PYTHONPATH", "")])
    return env


def _python(code: str, timeout: int = 900) -> str:
    proc = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=ROOT, env=_subprocess_env(),
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-5000:]
    return proc.stdout


PRELUDE = """
import warnings
import jax, jax.numpy as jnp, numpy as np
from fake_env import FakeEnv
from mjx_assembly.train import distributed as D
from mjx_assembly.train.config import TrainConfig
from mjx_assembly.train.trainer import make_train
assert jax.device_count() == 2, jax.devices()
cfg = TrainConfig().replace(backend="kinematic", num_envs=4, hidden_width=16, batch_size=8,
                            updates_per_step=2, warmup_steps=8, replay_capacity=80, steps_per_chunk=6)
env = FakeEnv()
key = jax.random.PRNGKey(3)

def assert_close(a, b, **tol):
    jax.tree.map(lambda x, y: np.testing.assert_allclose(np.asarray(x), np.asarray(y), **tol), a, b)
"""


def _tiny(**kw) -> TrainConfig:
    base = dict(backend="kinematic", num_envs=4, hidden_width=16, batch_size=8, updates_per_step=2,
                warmup_steps=8, replay_capacity=80, steps_per_chunk=6)
    base.update(kw)
    return TrainConfig().replace(**base)


# --- in-process -----------------------------------------------------------------------------------

@pytest.mark.parametrize("num_seeds", [1, 2])
def test_env_axes_of_the_learner_state(num_seeds):
    cfg = _tiny(num_seeds=num_seeds)
    init, _ = make_train(cfg, FakeEnv())
    abstract = jax.eval_shape(init, jax.random.PRNGKey(0))
    axes = D.env_axes(abstract, cfg.num_envs, num_seeds)
    lead = 1 if num_seeds > 1 else 0
    assert set(jax.tree.leaves(axes.env_state)) == {lead}
    assert axes.noise_state == lead
    assert set(jax.tree.leaves(axes.replay.data)) == {lead + 1}  # [T, E, ...]
    assert axes.replay.insert_pos is None and axes.replay.size is None
    for field in ("actor", "global_critic", "local_critic", "key", "counters"):
        assert all(a is None for a in jax.tree.leaves(getattr(axes, field), is_leaf=lambda x: x is None))
    mesh = D.make_mesh(1)
    shardings = D.state_shardings(abstract, mesh, cfg.num_envs, num_seeds)
    assert shardings.replay.data.obs.spec == jax.sharding.PartitionSpec(*([None] * (lead + 1)), "data")
    assert shardings.actor.opt_state is not None


def test_a_field_not_in_the_mapping_is_guessed_with_a_warning():
    class State(NamedTuple):
        actor: dict
        demos: jax.Array        # new field with an env axis second: [T, E, 3]
        scale: jax.Array        # new field without one

    s = State(actor={"w": jax.ShapeDtypeStruct((4, 4), jnp.float32)},
              demos=jax.ShapeDtypeStruct((7, 4, 3), jnp.float32), scale=jax.ShapeDtypeStruct((), jnp.float32))
    D._warned.clear()
    with pytest.warns(UserWarning, match="demos"):
        axes = D.env_axes(s, num_envs=4)
    assert axes.demos == 1 and axes.scale is None and axes.actor["w"] is None  # mapped: replicated


def test_device_count_errors_are_clear():
    with pytest.raises(D.DistributedError, match=r"num_envs \(6\) must be divisible .* \(4\)"):
        D.check_divisible(6, 8, 4)
    with pytest.raises(D.DistributedError, match="batch_size"):
        D.check_divisible(8, 6, 4)
    with pytest.raises(D.DistributedError, match="only 1"):
        D.check_devices(jax.device_count() + 1, 4, 8)
    with pytest.raises(D.DistributedError, match=">= 1"):
        D.check_devices(0, 4, 8)
    assert D.check_devices(None, 4, 8) == jax.device_count()
    assert not D.multi_host_requested({}) and D.multi_host_requested({"SLURM_NTASKS": "4"})
    assert D.multi_host_requested({"JAX_COORDINATOR_ADDRESS": "10.0.0.1:1234"})


@pytest.mark.parametrize("flags, text", [
    (["--devices", "0"], ">= 1"),
    (["--devices", "9"], "only 1"),
    (["--devices", "two"], "--devices"),
])
def test_bad_devices_flag_exits_2_with_one_line(flags, text, capsys, tmp_path):
    with pytest.raises(SystemExit) as exit_info:
        train.main(["--backend", "kinematic", "--num-envs", "2", "--batch-size", "8", "--no-progress",
                    "--out", str(tmp_path / "run"), *flags])
    assert exit_info.value.code == 2
    err = [l for l in capsys.readouterr().err.splitlines() if l.strip() and "warp" not in l]
    assert len(err) == 1 and "--devices" in err[0] and text in err[0], err
    assert not (tmp_path / "run").exists()  # nothing ran


# --- 2 devices (subprocesses) ---------------------------------------------------------------------

# The 2-device checks: each runs in turn in one subprocess (one start-up, and the trainers they
# share built and compiled once under the device-count flag), which reports each one's outcome by
# name.
SHARDED = """
init, run = make_train(cfg, env)
today, _ = jax.jit(run)(jax.jit(init)(key))
s1, _ = one.run_chunk(one.init(key))
jax.tree.map(lambda x, y: np.testing.assert_array_equal(np.asarray(x), np.asarray(y)), today, s1)

state = two.init(key)
assert state.replay.data.obs.sharding.spec == jax.sharding.PartitionSpec(None, "data")
assert len(state.replay.data.obs.addressable_shards) == 2
assert state.replay.data.obs.addressable_shards[0].data.shape[1] == 2  # E/2 per device
s2, m2 = two.run_chunk(state)
assert int(s2.counters.updates) == 4 * 2  # warm-up: 8 transitions = 2 vector steps
sr, mr = ref.run_chunk(ref.init(key))
assert_close(s2, sr, rtol=1e-5, atol=1e-6)
assert_close(m2, mr, rtol=1e-5, atol=1e-6)
moved = np.abs(np.asarray(jax.tree.leaves(s2.actor.params)[0]) - np.asarray(jax.tree.leaves(today.actor.params)[0]))
print("differs from the unstratified draw:", moved.max() > 0)

hlo = two.run_chunk.lower(state).compile().as_text()
assert "all-reduce" in hlo
assert "all-gather" not in hlo, [l for l in hlo.splitlines() if "all-gather" in l][:3]

# One update on a fixed global batch: sharded along B on 2 devices vs on one device.
from mjx_assembly.agents.algorithms import Nets, layout_for_env, make_model
from mjx_assembly.agents import replay
model = make_model(cfg.agent, layout_for_env(cfg.agent.algo, env), env.obs_size, env.action_size)
nets = Nets(s2.actor, s2.global_critic, s2.local_critic)
batch = replay.sample(jax.device_get(s2.replay), jax.random.PRNGKey(7), 8, cfg.env.gamma, 1)
nets, batch = jax.device_get((nets, batch))
upd = lambda n, b: model.update(n, b, jax.random.PRNGKey(1), jnp.int32(0))
single = jax.jit(upd)(nets, batch)
mesh = D.make_mesh(2)
rep = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec())
dat = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("data"))
sharded = jax.jit(upd, in_shardings=(rep, dat), out_shardings=rep)(nets, batch)
assert_close(single, sharded, rtol=1e-5, atol=1e-6)
"""

MOVES = """
from mjx_assembly.train.checkpoint import Checkpointer
s2, _ = two.run_chunk(two.init(key))
c = Checkpointer(FROM2, 1, 2); c.save(1, s2, {}, {"chunk": 1}); c.close()
c = Checkpointer(FROM2, 1, 2)
r1, _, meta = c.restore(ref.abstract_state()); c.close()
assert meta["chunk"] == 1
assert_close(r1, s2, rtol=0, atol=0)
assert r1.replay.data.obs.sharding.num_devices == 1
a, _ = two.run_chunk(s2)
b, _ = ref.run_chunk(ref.place(r1))
assert_close(a, b, rtol=1e-5, atol=1e-6)

s1, _ = one.run_chunk(one.init(key))
c = Checkpointer(FROM1, 1, 2); c.save(1, s1, {}, {"chunk": 1}); c.close()
c = Checkpointer(FROM1, 1, 2)
r2, _, _ = c.restore(two.abstract_state()); c.close()
assert_close(r2, s1, rtol=0, atol=0)
assert r2.replay.data.obs.sharding.spec == jax.sharding.PartitionSpec(None, "data")
assert r2.replay.data.obs.sharding.num_devices == 2
r2, _ = two.run_chunk(two.place(r2))
assert int(r2.counters.chunks) == 2
"""

# The sharded trainers both checks use, built once: the second check runs their compiled programs.
SETUP = """
one = D.make_sharded_train(cfg, env, D.make_mesh(1))
two = D.make_sharded_train(cfg, env, D.make_mesh(2))
ref = D.make_sharded_train(cfg, env, D.make_mesh(1), sample_shards=2)
"""

RUN_CHECKS = """
import traceback
for name, code in CHECKS.items():
    try:
        exec(code, dict(globals()))
        print(f"CHECK {name} OK", flush=True)
    except BaseException:
        print(f"CHECK {name} FAILED\\n" + traceback.format_exc(), flush=True)
"""


@pytest.fixture(scope="module")
def two_devices(tmp_path_factory) -> str:
    """The output of one 2-device subprocess that ran SHARDED and MOVES."""
    tmp = tmp_path_factory.mktemp("two_devices")
    checks = {"sharded": SHARDED,
              "moves": MOVES.replace("FROM2", repr(str(tmp / "from2"))).replace("FROM1", repr(str(tmp / "from1")))}
    return _python(PRELUDE + SETUP + f"CHECKS = {checks!r}\n" + RUN_CHECKS)


def test_sharded_chunk_equals_single_device_on_the_same_global_batch(two_devices):
    """(1) On a 1-device mesh the sharded path is today's jit(run_chunk), bit for bit. (2) A chunk on
    2 devices (each samples half of every batch from its own env shard; XLA all-reduces the
    gradients) equals the same chunk on 1 device fed the same global batches (sample_shards=2):
    params, optimizer states, replay, env states all close after 6 vector steps with 6 updates.
    (3) A single update on a batch sharded over 2 devices equals the unsharded update, and the
    compiled chunk all-reduces and never all-gathers the replay."""
    assert "CHECK sharded OK" in two_devices, two_devices


def test_checkpoints_move_between_device_counts(two_devices):
    """Saved on 2 devices, restored on 1 (and 1 -> 2): same values, the target mesh's shardings,
    and the restored state trains on. 2->1 then continues exactly like the 2-device run would
    (its single-device reference, sample_shards=2)."""
    assert "CHECK moves OK" in two_devices, two_devices


def test_train_cli_on_2_devices_then_resume_on_1(tmp_path):
    """train.py --devices 2 on the kinematic env writes metrics and checkpoints; --resume --devices 1
    continues the same run from them; num-envs not divisible by --devices exits 2 with one line."""
    run = str(tmp_path / "run")
    tiny = ["--backend", "kinematic", "--num-envs", "4", "--steps-per-chunk", "8", "--warmup-steps", "8",
            "--replay-capacity", "200", "--hidden-width", "16", "--batch-size", "8",
            "--updates-per-step", "1", "--total-episodes", "100000", "--checkpoint-every", "1",
            "--no-progress", "--no-tensorboard", "--out", run]

    def train(*args):
        return subprocess.run([sys.executable, os.path.join(ROOT, "train.py"), *args], cwd=ROOT,
                              env=_subprocess_env(), capture_output=True, text=True, timeout=900)

    bad = train(*tiny[:-2], "--out", str(tmp_path / "bad"), "--num-envs", "3", "--devices", "2")
    err = [l for l in bad.stderr.splitlines() if l.strip() and "warp" not in l]
    assert bad.returncode == 2 and len(err) == 1 and "num_envs (3)" in err[0], bad.stderr

    first = train(*tiny, "--devices", "2", "--max-chunks", "2")
    assert first.returncode == 0, first.stdout + first.stderr
    assert "2 device(s)" in first.stdout
    resumed = train("--out", run, "--resume", "--devices", "1", "--max-chunks", "3", "--no-progress",
                    "--no-tensorboard")
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert "resuming" in resumed.stdout and "1 device(s)" in resumed.stdout
    with open(os.path.join(run, "metrics.jsonl")) as f:
        rows = [l for l in f if l.strip()]
    assert len(rows) == 3
