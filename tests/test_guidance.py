"""Expert guidance: the behaviour-cloning term of the actor loss, its Q-filter and anneal, and the
expert-driven envs of the training loop. That the guided preset learns to assemble is guarded by
test_first_hour's run of ``python train.py`` (the default CPU run is that preset)."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from fake_env import FakeEnv
from mjx_assembly import make_env
from mjx_assembly.agents.algorithms import layout_for_env, make_model
from mjx_assembly.agents.config import AgentConfig
from mjx_assembly.agents.types import Batch
from mjx_assembly.configs import ConfigError
from mjx_assembly.train.config import TrainConfig, preset
from mjx_assembly.train.trainer import exploration_scales, make_train

ENV = FakeEnv()


def _batch(key, batch_size=8) -> Batch:
    k = jax.random.split(key, 6)
    return Batch(obs=jax.random.normal(k[0], (batch_size, ENV.obs_size)),
                 action=jax.random.uniform(k[1], (batch_size, 6), minval=-1, maxval=1),
                 reward=jax.random.normal(k[2], (batch_size,)),
                 local_rewards=jax.random.normal(k[3], (batch_size, 2)),
                 next_obs=jax.random.normal(k[4], (batch_size, ENV.obs_size)),
                 discount=jnp.full((batch_size,), 0.99),
                 expert_action=jax.random.uniform(k[5], (batch_size, 6), minval=-1, maxval=1))


@functools.lru_cache(maxsize=None)
def _setup(algo="dmddpg", **kw):
    config = AgentConfig(hidden_width=16, algo=algo, **kw)
    model = make_model(config, layout_for_env(algo, ENV), ENV.obs_size, ENV.action_size)
    return config, model, jax.jit(model.init)(jax.random.PRNGKey(0))


def _zero(tree):
    return jax.tree.map(jnp.zeros_like, tree)


def _tree_close(a, b, **tol):
    jax.tree.map(lambda x, y: np.testing.assert_allclose(np.asarray(x), np.asarray(y), **tol), a, b)


@pytest.mark.parametrize("algo", ["dmddpg", "ddpg"])
def test_bc_gradient_alone_when_critics_are_zero(algo):
    """With every critic parameter zeroed, Q ≡ 0 gives the actor no gradient, so the actor loss's
    gradient — and the actor step the update takes — is exactly that of w · mean ||π(o) − a*||²."""
    config, model, nets = _setup(algo, bc_weight=0.5)
    batch = _batch(jax.random.PRNGKey(1))
    nets = nets._replace(global_critic=nets.global_critic._replace(
        params=_zero(nets.global_critic.params), target_params=_zero(nets.global_critic.params)),
        local_critic=nets.local_critic._replace(params=_zero(nets.local_critic.params),
                                                target_params=_zero(nets.local_critic.params)))
    step = jnp.int32(0)

    def bc_only(p):
        a = model.policy(p, batch.obs)
        return 0.5 * jnp.mean(jnp.sum((a - batch.expert_action) ** 2, axis=-1))

    g_loss = jax.jit(jax.grad(lambda p: model.actor_loss(p, nets.global_critic.params,
                                                         nets.local_critic.params, batch, step)[0]))
    want = jax.jit(jax.grad(bc_only))(nets.actor.params)
    _tree_close(g_loss(nets.actor.params), want, rtol=1e-5, atol=1e-8)
    assert all(float(jnp.abs(x).max()) > 0 for x in jax.tree.leaves(want))

    # The update's actor step is one Adam step on that gradient (critics zero: their update moves
    # them, but the actor step uses the critics after their own step; so compare with lr-free check
    # on a model whose critic lr is negligible).
    config2, model2, _ = _setup(algo, bc_weight=0.5, critic_lr=1e-30)
    new, metrics = jax.jit(model2.update)(nets, batch, jax.random.PRNGKey(2), step)
    opt = optax.adam(config2.actor_lr)
    upd, _ = opt.update(want, opt.init(nets.actor.params), nets.actor.params)
    _tree_close(new.actor.params, optax.apply_updates(nets.actor.params, upd), rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(float(metrics["loss/bc"]), 2 * float(jax.jit(bc_only)(nets.actor.params)),
                               rtol=1e-5)


def test_q_filter_masks_samples_where_the_critic_prefers_the_policy():
    _, model, nets = _setup("maddpg", bc_weight=1.0, bc_q_filter=True)
    batch = _batch(jax.random.PRNGKey(3), batch_size=64)
    p, gp = nets.actor.params, nets.global_critic.params
    bc, kept = jax.jit(model.bc_terms)(p, gp, batch.obs, batch.expert_action)
    a = model.policy(p, batch.obs)
    mask = (model.global_q(gp, batch.obs, batch.expert_action)[0] > model.global_q(gp, batch.obs, a)[0])
    mask = np.asarray(mask, np.float32)
    assert 0 < mask.mean() < 1  # a random critic prefers each side somewhere
    sq = np.sum((np.asarray(a) - np.asarray(batch.expert_action)) ** 2, axis=-1)
    np.testing.assert_allclose(float(bc), float(np.mean(mask * sq)), rtol=1e-5)
    np.testing.assert_allclose(float(kept), mask.mean(), rtol=1e-6)
    # Masked samples carry no gradient: the loss's gradient equals that of the kept samples alone.
    keep = jnp.asarray(mask > 0)
    g = jax.grad(lambda p: model.bc_terms(p, gp, batch.obs, batch.expert_action)[0])(p)
    g_kept = jax.grad(lambda p: jnp.sum(jnp.where(keep, jnp.sum(
        (model.policy(p, batch.obs) - batch.expert_action) ** 2, axis=-1), 0.0)) / 64)(p)
    _tree_close(g, g_kept, rtol=1e-5, atol=1e-8)


def test_bc_weight_anneals_linearly_to_zero():
    _, model, nets = _setup("ddpg", bc_weight=2.0, bc_anneal_steps=100)
    batch = _batch(jax.random.PRNGKey(4))
    weights = [float(model.actor_loss(nets.actor.params, nets.global_critic.params, {}, batch,
                                      jnp.int32(t))[1]["bc/weight"]) for t in (0, 50, 100, 500)]
    np.testing.assert_allclose(weights, [2.0, 1.0, 0.0, 0.0], atol=1e-6)


def test_bc_needs_labels_and_validation():
    _, model, nets = _setup("ddpg", bc_weight=1.0)
    with pytest.raises(ValueError, match="expert labels"):
        model.actor_loss(nets.actor.params, nets.global_critic.params, {},
                         _batch(jax.random.PRNGKey(5))._replace(expert_action=None), jnp.int32(0))
    for bad, field in [(dict(expert_fraction=1.5), "expert_fraction"), (dict(bc_weight=-1.0), "bc_weight"),
                       (dict(bc_anneal_steps=-1), "bc_anneal_steps"), (dict(expert_noise=-0.1), "expert_noise")]:
        with pytest.raises(ConfigError, match=field):
            TrainConfig().replace(**bad)
    paper = preset("paper")
    assert paper.expert_fraction == 0 and paper.agent.bc_weight == 0 and not paper.uses_expert


def test_expert_envs_act_with_the_expert_and_every_transition_is_labelled():
    """On the kinematic toy: the first round(f·E) envs send the expert's action (noise 0), the others
    the actor's; every stored transition carries the expert's label for its own state."""
    cfg = TrainConfig().replace(backend="kinematic", num_envs=4, hidden_width=16, batch_size=8, updates_per_step=1,
                      warmup_steps=0, replay_capacity=40, steps_per_chunk=5, expert_fraction=0.5,
                      bc_weight=1.0, exploration_noise=0.0, obs_joint_angles=True)
    assert cfg.num_expert_envs == 2
    init, run_chunk = make_train(cfg, make_env(cfg.env))
    state, metrics = jax.jit(run_chunk)(jax.jit(init)(jax.random.PRNGKey(0)))
    data = state.replay.data
    assert data.expert_action.shape == (10, 4, 6)
    np.testing.assert_allclose(np.asarray(data.action[:5, :2]), np.asarray(data.expert_action[:5, :2]),
                               atol=1e-6)
    assert not np.allclose(np.asarray(data.action[:5, 2:]), np.asarray(data.expert_action[:5, 2:]))
    assert "learner_success_rate" in metrics and "loss/bc" in metrics


def test_exploration_noise_spread_and_greedy_envs():
    """exploration_noise_min spreads a fixed std per noisy learner env, geometrically up to
    exploration_noise; greedy_fraction's envs (the last) store the actor's action exactly and their
    episodes alone make the greedy_* metrics."""
    cfg = TrainConfig().replace(backend="kinematic", num_envs=8, hidden_width=16, batch_size=8, updates_per_step=1,
                      warmup_steps=0, replay_capacity=400, steps_per_chunk=40, expert_fraction=0.25,
                      bc_weight=1.0, actor_lr=1e-12, exploration_noise=0.1, exploration_noise_min=0.01,
                      greedy_fraction=0.125, max_episode_steps=10,
                      obs_joint_angles=True)
    scales = exploration_scales(cfg)
    np.testing.assert_allclose(scales, [0, 0, *np.geomspace(0.01, 0.1, 5), 0])
    np.testing.assert_allclose(exploration_scales(cfg.replace(exploration_noise_min=0.0))[2:7], 0.1)
    with pytest.raises(ConfigError, match="exploration_noise_min"):
        cfg.replace(exploration_noise_min=0.2)
    with pytest.raises(ConfigError, match="greedy_fraction"):
        cfg.replace(greedy_fraction=1.0)
    with pytest.raises(ConfigError, match="leave no room"):
        cfg.replace(expert_fraction=1.0)
    env = make_env(cfg.env)
    init, run_chunk = make_train(cfg, env)
    state0 = jax.jit(init)(jax.random.PRNGKey(0))
    state, metrics = jax.jit(run_chunk)(state0)
    model = make_model(cfg.agent, layout_for_env(cfg.agent.algo, env), env.obs_size, env.action_size)
    data = state.replay.data
    residual = np.asarray(data.action - jax.vmap(jax.vmap(
        lambda o: model.policy(state0.actor.params, o)))(data.obs))
    residual = residual[cfg.warmup_vector_steps:40]  # warm-up steps act uniformly at random
    measured = residual[:, 2:7].transpose(1, 0, 2).reshape(5, -1).std(axis=1)
    np.testing.assert_allclose(measured, scales[2:7], rtol=0.3)
    np.testing.assert_allclose(residual[:, 7], 0.0, atol=1e-6)
    done = np.asarray(data.done[:40])
    assert float(metrics["greedy_episodes_this_chunk"]) == done[:, 7].sum() > 0
    assert float(metrics["learner_episodes_this_chunk"]) == done[:, 2:].sum()
    for k in ("greedy_success_rate", "greedy_collision_rate", "greedy_mean_episode_return"):
        assert np.isfinite(float(metrics[k])), k
