"""The training chunk: scan equals stepping one by one, seeds, config validation, learning on the toy."""

from __future__ import annotations

import dataclasses
import glob
import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fake_env import FakeEnv
from mjx_assembly import make_env
from mjx_assembly.agents.config import AgentConfig
from mjx_assembly.configs import ConfigError
from mjx_assembly.env.config import EnvConfig, experiment_settings
from mjx_assembly.train import trainer
from mjx_assembly.train.config import TrainConfig, preset, setting_home
from mjx_assembly.train.trainer import chunk_row, make_train

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _tiny(**kw) -> TrainConfig:
    base = dict(backend="kinematic", num_envs=3, hidden_width=16, batch_size=8, updates_per_step=2,
                warmup_steps=9, replay_capacity=60, steps_per_chunk=6)
    base.update(kw)
    return TrainConfig().replace(**base)


def test_scanned_chunk_equals_steps_run_one_by_one():
    """One chunk of 6 vector steps (crossing the end of warm-up at step 3) gives the same learner
    state as 6 chunks of one step run from a Python loop."""
    env = FakeEnv()
    init, run6 = make_train(_tiny(), env)
    _, run1 = make_train(_tiny(steps_per_chunk=1), env)
    state0 = jax.jit(init)(jax.random.PRNGKey(3))
    scanned, metrics = jax.jit(run6)(state0)
    stepped = state0
    run1 = jax.jit(run1)
    for _ in range(6):
        stepped, _ = run1(stepped)
    assert int(scanned.counters.updates) == 3 * 2  # steps 3, 4, 5 learn, 2 updates each
    assert int(scanned.replay.size) == 6 and int(scanned.counters.vector_steps) == 6
    stepped = stepped._replace(counters=stepped.counters._replace(chunks=scanned.counters.chunks))
    jax.tree.map(lambda a, b: np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=2e-5, atol=1e-6),
                 scanned, stepped)
    # The learner moved, the replay holds the stepped transitions.
    assert not np.allclose(jax.tree.leaves(scanned.actor.params)[0], jax.tree.leaves(state0.actor.params)[0])
    row = chunk_row(metrics, _tiny().num_envs)
    for key in ("episodes", "env_steps", "mean_episode_return", "cumulative_average_return", "success_rate",
                "collision_rate", "out_of_workspace_rate", "episode_length", "reward/distance",
                "loss/critic_global", "loss/critic_local", "loss/actor", "q/mean"):
        assert key in row
    assert row["env_steps"] == 18


def test_actor_average_follows_the_online_actor_after_each_learning_step():
    """actor_average_rate: the slow average, stepped one vector step per chunk from a Python loop,
    equals the average computed here from the online actor after each step; warm-up steps leave it."""
    rate = 0.25
    init, run1 = make_train(_tiny(steps_per_chunk=1, actor_average_rate=rate), FakeEnv())
    state = jax.jit(init)(jax.random.PRNGKey(3))
    expected = state.actor.params
    jax.tree.map(np.testing.assert_array_equal, state.actor_average, expected)
    run1 = jax.jit(run1)
    for step in range(6):
        state, _ = run1(state)
        if step >= 3:  # warm-up: 9 transitions of 3 envs
            expected = jax.tree.map(lambda a, p: a + rate * (p - a), expected, state.actor.params)
        jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-6, atol=1e-7),
                     state.actor_average, expected)
    assert not np.allclose(jax.tree.leaves(state.actor_average)[0], jax.tree.leaves(state.actor.params)[0])
    assert make_train(_tiny(), FakeEnv())[0](jax.random.PRNGKey(3)).actor_average is None


def test_num_seeds_vmaps_the_whole_learner():
    env = FakeEnv()
    config = _tiny(algo="ddpg", num_seeds=2, steps_per_chunk=4)
    init, run = make_train(config, env)
    state = jax.jit(init)(jax.random.PRNGKey(0))
    assert state.replay.data.obs.shape[:3] == (2, 20, 3)  # [seed, T, E]
    state, metrics = jax.jit(run)(state)
    row = chunk_row(metrics, config.num_envs)
    assert row["env_steps"] == [4 * config.num_envs] * 2
    assert isinstance(row["loss/actor"], list) and len(row["loss/actor"]) == 2
    a, b = (jax.tree.leaves(state.actor.params)[0][i] for i in range(2))
    assert not np.allclose(a, b)  # independent seeds


def test_a_new_loss_key_reaches_the_chunk_metrics(monkeypatch):
    """The warm-up branch (no update yet) returns zeros shaped like what the update reports, so a
    metric added to the update needs no second list in the trainer."""
    real = trainer.make_model

    def with_extra_metric(*args):
        model = real(*args)

        def update(nets, batch, key, step):
            nets, metrics = model.update(nets, batch, key, step)
            return nets, {**metrics, "loss/extra": jnp.float32(2.0)}

        return model._replace(update=update)

    monkeypatch.setattr(trainer, "make_model", with_extra_metric)
    init, run_chunk = make_train(_tiny(), FakeEnv())
    _, metrics = jax.jit(run_chunk)(jax.jit(init)(jax.random.PRNGKey(0)))
    # 6 steps, warm-up for the first 3: the mean over the 3 learning steps.
    np.testing.assert_allclose(float(metrics["loss/extra"]), 2.0)


def test_chunk_row_counts_env_steps_past_int32():
    # 2^30 vector steps of 4096 envs: the device's int32 product would have wrapped.
    row = chunk_row({"vector_steps": np.int32(2**30), "success_rate": np.float32(np.nan),
                     "episodes": np.array([3, 4], np.int32)}, 4096)
    assert row == {"env_steps": 2**42, "success_rate": None, "episodes": [3, 4]}


@pytest.mark.parametrize("bad, field", [
    (dict(algo="ppo"), "algo"), (dict(num_envs=0), "num_envs"), (dict(tau=0.0), "tau"),
    (dict(gamma=1.5), "gamma"), (dict(experiment=5), "experiment"), (dict(nope=1), "nope"),
    (dict(sigma=-1.0), "sigma"),
])
def test_config_validation_names_the_field(bad, field):
    with pytest.raises(ConfigError, match=field):
        TrainConfig().replace(**bad)


def test_presets():
    paper = preset("paper")
    assert (paper.env.gamma, paper.agent.actor_lr, paper.agent.critic_lr, paper.agent.tau,
            paper.batch_size, paper.total_episodes) == (0.99, 1e-4, 1e-3, 0.01, 64, 15000)
    assert not (paper.agent.twin_critics or paper.agent.target_noise or paper.agent.policy_delay > 1
                or paper.n_step > 1)
    assert preset("gpu").num_envs >= 1000
    assert preset("cpu", algo="ddpg").agent.algo == "ddpg"
    cfg = preset("paper", **experiment_settings(4))
    assert cfg.env.hole_pos_range == (0.1, 0.1) and cfg.env.hole_tilt > 0
    assert TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    with pytest.raises(ConfigError):
        preset("fast")


def test_every_setting_lives_in_one_place():
    """No field name in two parts of the tree, and the facts the env owns are not the run's."""
    names = [f.name for cls in (TrainConfig, EnvConfig, AgentConfig) for f in dataclasses.fields(cls)]
    assert len(names) == len(set(names))
    for name in ("task", "backend", "max_episode_steps", "gamma"):
        assert setting_home(name) == "env"
    assert setting_home("algo") == "agent" and setting_home("num_envs") == "run"
    cfg = TrainConfig().replace(task="round", gamma=0.5, algo="ddpg", num_envs=4)
    assert (cfg.env.task, cfg.env.gamma, cfg.agent.algo, cfg.num_envs) == ("round", 0.5, "ddpg", 4)


def test_earlier_flat_config_json_migrates_to_the_same_run():
    """The flat layout (task, backend, max_episode_steps, gamma and experiment in the run config,
    env_overrides applied last): rebuilt as that version built its env."""
    flat = {"algo": "maddpg", "task": "round", "backend": "kinematic", "experiment": 4,
            "max_episode_steps": 150, "gamma": 0.98, "num_envs": 8, "hidden_width": 32,
            "env_overrides": {"hole_tilt": 0.3, "obs_joint_angles": True, "hole_pos_range": [0.05, 0.0]}}
    cfg = TrainConfig.from_dict(flat)
    assert (cfg.agent.algo, cfg.agent.hidden_width, cfg.num_envs) == ("maddpg", 32, 8)
    assert (cfg.env.task, cfg.env.backend, cfg.env.max_episode_steps, cfg.env.gamma) == (
        "round", "kinematic", 150, 0.98)
    assert cfg.env.hole_tilt == 0.3 and cfg.env.hole_pos_range == (0.05, 0.0) and cfg.env.obs_joint_angles
    with pytest.raises(ConfigError, match="gamma"):
        TrainConfig.from_dict({**flat, "env_overrides": {"gamma": 0.5}})
    with pytest.raises(ConfigError, match="nope"):
        TrainConfig.from_dict({**flat, "nope": 1})
    with pytest.raises(ConfigError, match="nope"):
        TrainConfig.from_dict({**cfg.to_dict(), "env": {**cfg.to_dict()["env"], "nope": 1}})


@pytest.mark.parametrize("path", sorted(glob.glob(os.path.join(ROOT, "checkpoints", "*", "config.json"))),
                         ids=lambda p: os.path.basename(os.path.dirname(p)))
def test_shipped_config_json_reads_and_round_trips(path):
    """Every shipped run's config.json (the flat layout) reads into the tree, and the tree's own
    config.json reads back to the same config. That they still evaluate as shipped is
    test_evaluation's test_shipped_*."""
    cfg = TrainConfig.from_dict(json.load(open(path))["config"])
    assert TrainConfig.from_dict(json.loads(json.dumps(cfg.to_dict()))) == cfg
    assert cfg.env.action_space == "cartesian" and cfg.env.obs_relative_pose  # as they were trained


@pytest.mark.parametrize("algo", ["dmddpg", "maddpg", "ddpg"])
def test_learns_on_kinematic_toy(algo):
    """A clear return gain on the kinematic toy env within a CPU budget of about a minute.

    Simplified setting (the 'cpu' preset): 50-step episodes, potential-based shaping toward the
    hole (shaping_potential=1), joint angles in the observations, TD3 twin critics + target
    smoothing + delayed actor. Random actions leave the 0.6 m workspace within ~10 steps (return
    ≈ −100); a learned policy stays inside and drifts toward the hole (return near 0). A broken
    update (wrong sign, no gradient) stays near −100. Plain DDPG-style learners on this cliff still
    fall back now and then, so the test asks for a clear gain in some 3-chunk window, not for
    convergence.
    """
    cfg = preset("cpu", algo=algo)
    init, run_chunk = make_train(cfg, make_env(cfg.env))
    state = jax.jit(init)(jax.random.PRNGKey(0))
    run_chunk = jax.jit(run_chunk)
    returns = []
    for _ in range(LEARN_CHUNKS):
        state, metrics = run_chunk(state)
        returns.append(chunk_row(metrics, cfg.num_envs)["mean_episode_return"])
    first = np.mean(returns[:3])
    best = max(np.mean(returns[i:i + 3]) for i in range(5, LEARN_CHUNKS - 2))
    assert first < -80, returns
    assert best > first + 50, returns


LEARN_CHUNKS = 45
