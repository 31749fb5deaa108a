"""The training chunk: scan equals stepping one by one, seeds, config validation, learning on the toy."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fake_env import FakeEnv
from mjx_assembly.env.config import ConfigError
from mjx_assembly.train.config import TrainConfig, preset
from mjx_assembly.train.trainer import chunk_row, make_train


def _tiny(**kw) -> TrainConfig:
    base = dict(backend="kinematic", num_envs=3, hidden_width=16, batch_size=8, updates_per_step=2,
                warmup_steps=9, replay_capacity=60, steps_per_chunk=6)
    base.update(kw)
    return TrainConfig(**base)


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


def test_chunk_row_counts_env_steps_past_int32():
    # 2^30 vector steps of 4096 envs: the device's int32 product would have wrapped.
    row = chunk_row({"vector_steps": np.int32(2**30), "success_rate": np.float32(np.nan),
                     "episodes": np.array([3, 4], np.int32)}, 4096)
    assert row == {"env_steps": 2**42, "success_rate": None, "episodes": [3, 4]}


@pytest.mark.parametrize("bad, field", [
    (dict(algo="ppo"), "algo"), (dict(num_envs=0), "num_envs"), (dict(tau=0.0), "tau"),
    (dict(gamma=1.5), "gamma"), (dict(experiment=5), "experiment"),
    (dict(env_overrides=(("nope", 1),)), "nope"), (dict(env_overrides=(("sigma", -1.0),)), "sigma"),
])
def test_config_validation_names_the_field(bad, field):
    with pytest.raises(ConfigError, match=field):
        TrainConfig(**bad)


def test_presets():
    paper = preset("paper")
    assert (paper.gamma, paper.actor_lr, paper.critic_lr, paper.tau, paper.batch_size,
            paper.total_episodes) == (0.99, 1e-4, 1e-3, 0.01, 64, 15000)
    assert not (paper.twin_critics or paper.target_noise or paper.policy_delay > 1 or paper.n_step > 1)
    assert preset("gpu").num_envs >= 1000
    assert preset("cpu", algo="ddpg").algo == "ddpg"
    cfg = preset("paper", experiment=4)
    env_cfg = cfg.env_config()
    assert env_cfg.hole_pos_range == (0.1, 0.1) and env_cfg.hole_tilt > 0 and env_cfg.gamma == cfg.gamma
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ConfigError):
        preset("fast")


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
    from mjx_assembly.train.trainer import build_env

    cfg = preset("cpu", algo=algo)
    init, run_chunk = make_train(cfg, build_env(cfg))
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
