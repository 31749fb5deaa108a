"""The update of algorithms.py: gradient paths, the MADDPG/DMDDPG relation, soft updates, layouts."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from fake_env import FakeEnv
from mjx_assembly.agents.algorithms import (actor_learning_rate, agent_actions, agent_obs, joint_action,
                                            layout_for_env, make_layout, make_model, soft_update)
from mjx_assembly.agents.config import AgentConfig
from mjx_assembly.agents.types import Batch
from mjx_assembly.configs import ConfigError

ENV = FakeEnv()


def _config(**kw) -> AgentConfig:
    return AgentConfig(hidden_width=16, **kw)


def _batch(key, batch_size=8) -> Batch:
    k = jax.random.split(key, 5)
    return Batch(obs=jax.random.normal(k[0], (batch_size, ENV.obs_size)),
                 action=jax.random.uniform(k[1], (batch_size, 6), minval=-1, maxval=1),
                 reward=jax.random.normal(k[2], (batch_size,)),
                 local_rewards=jax.random.normal(k[3], (batch_size, 2)),
                 next_obs=jax.random.normal(k[4], (batch_size, ENV.obs_size)),
                 discount=jnp.full((batch_size,), 0.99))


@functools.lru_cache(maxsize=None)
def _setup(algo, **kw):
    """(config, model, initial nets), shared by the tests: every jitted function costs seconds."""
    config = _config(algo=algo, **kw)
    model = make_model(config, layout_for_env(algo, ENV), ENV.obs_size, ENV.action_size)
    return config, model, jax.jit(model.init)(jax.random.PRNGKey(0))


def _model(algo, **kw):
    return _setup(algo, **kw)[:2]


def _nets(algo, **kw):
    return _setup(algo, **kw)[2]


def _tree_close(a, b, **tol):
    jax.tree.map(lambda x, y: np.testing.assert_allclose(np.asarray(x), np.asarray(y), **tol), a, b)


def test_layouts_partition_state_and_actions():
    multi = layout_for_env("dmddpg", ENV)
    single = layout_for_env("ddpg", ENV)
    assert multi.num_agents == 2 and multi.agent_action_size == 3
    assert single.num_agents == 1 and single.agent_action_size == 6
    assert single.agent_obs_size == ENV.obs_size
    s = jnp.arange(ENV.obs_size, dtype=jnp.float32)
    np.testing.assert_array_equal(agent_obs(multi, s)[0], s[ENV.agent_obs_indices[0]])
    a = jnp.arange(6, dtype=jnp.float32)
    np.testing.assert_array_equal(joint_action(multi, agent_actions(multi, a), 6), a)
    np.testing.assert_array_equal(joint_action(single, agent_actions(single, a), 6), a)


def test_uneven_agent_observations_are_zero_padded():
    layout = make_layout(True, (np.array([0, 1]), np.array([2, 3, 4])), ((0, 1, 2), (3, 4, 5)))
    o = agent_obs(layout, jnp.arange(1.0, 6.0))
    np.testing.assert_array_equal(o, [[1, 2, 0], [3, 4, 5]])


def test_dmddpg_actor_gradient_is_sum_of_both_critic_paths():
    config, model = _model("dmddpg")
    nets = _nets("dmddpg")
    obs = _batch(jax.random.PRNGKey(1)).obs
    gp, lp = nets.global_critic.params, nets.local_critic.params

    def total(p):
        g, l = model.actor_loss_terms(p, gp, lp, obs)
        return g + l

    grad_total = jax.jit(jax.grad(total))(nets.actor.params)

    # Each path alone, by autodiff of that critic composed with the policy only.
    def global_only(p):
        return -jnp.mean(model.global_q(gp, obs, model.policy(p, obs))[0])

    def local_only(p):
        return -jnp.mean(jnp.sum(model.local_q(lp, obs, model.policy(p, obs))[0], axis=-1))

    grad_sum = jax.jit(lambda p: jax.tree.map(jnp.add, jax.grad(global_only)(p),
                                              jax.grad(local_only)(p)))(nets.actor.params)
    _tree_close(grad_total, grad_sum, rtol=1e-5, atol=1e-7)

    # And by the chain rule of Eq 16: (∇_a Q_global + ∇_{a_i} Q_i) pulled back through π.
    @jax.jit
    def chain_rule(p):
        action, vjp = jax.vjp(lambda p: model.policy(p, obs), p)
        dq_da = jax.grad(lambda a: -jnp.mean(model.global_q(gp, obs, a)[0])
                         - jnp.mean(jnp.sum(model.local_q(lp, obs, a)[0], axis=-1)))(action)
        return vjp(dq_da)[0]

    _tree_close(grad_total, chain_rule(nets.actor.params), rtol=1e-5, atol=1e-7)

    # Both paths really contribute, and agent i's local critic touches only actor i.
    g_local = jax.jit(jax.grad(local_only))(nets.actor.params)
    assert all(float(jnp.abs(x).max()) > 0 for x in jax.tree.leaves(g_local))
    lp_agent0_only = jax.tree.map(lambda x: x.at[:, 1].set(0.0), lp)
    g0 = jax.jit(jax.grad(lambda p: -jnp.mean(model.local_q(lp_agent0_only, obs, model.policy(p, obs))[0][..., 0])))(
        nets.actor.params)
    assert all(float(jnp.abs(x[1]).max()) == 0 for x in jax.tree.leaves(g0))


def test_maddpg_equals_dmddpg_without_local_term():
    _, dm = _model("dmddpg")
    _, ma = _model("maddpg")
    key = jax.random.PRNGKey(0)
    dm_nets, ma_nets = _nets("dmddpg"), _nets("maddpg")
    # Same actor and global critic initialization (the local critics are extra in DMDDPG).
    _tree_close(dm_nets.actor.params, ma_nets.actor.params)
    _tree_close(dm_nets.global_critic.params, ma_nets.global_critic.params)
    assert ma_nets.local_critic.params == {}
    batch = _batch(jax.random.PRNGKey(1))
    obs = batch.obs

    g_ma = jax.grad(lambda p: sum(ma.actor_loss_terms(p, ma_nets.global_critic.params, {}, obs)))(
        ma_nets.actor.params)
    g_dm_global = jax.grad(lambda p: dm.actor_loss_terms(
        p, dm_nets.global_critic.params, dm_nets.local_critic.params, obs)[0])(dm_nets.actor.params)
    _tree_close(g_ma, g_dm_global, rtol=1e-6, atol=1e-8)

    # Whole updates: DMDDPG with the local term weighted 0 moves actor and global critic like MADDPG.
    _, dm0 = _model("dmddpg", local_critic_weight=0.0)
    new_ma, m_ma = jax.jit(ma.update)(ma_nets, batch, key, jnp.int32(0))
    new_dm, m_dm = jax.jit(dm0.update)(dm_nets, batch, key, jnp.int32(0))
    _tree_close(new_ma.actor.params, new_dm.actor.params, rtol=1e-5, atol=1e-7)
    _tree_close(new_ma.global_critic.params, new_dm.global_critic.params, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(m_ma["loss/critic_global"], m_dm["loss/critic_global"], rtol=1e-6)


def test_soft_update():
    target = {"w": jnp.ones(3), "b": jnp.zeros(())}
    online = {"w": jnp.full(3, 3.0), "b": jnp.ones(())}
    out = soft_update(target, online, 0.01)
    np.testing.assert_allclose(out["w"], 1.02, rtol=1e-6)
    np.testing.assert_allclose(out["b"], 0.01, rtol=1e-6)

    # Inside the update: targets move by τ toward the *new* online parameters.
    config, model = _model("dmddpg")
    nets = _nets("dmddpg")
    nets = nets._replace(actor=nets.actor._replace(
        target_params=jax.tree.map(jnp.zeros_like, nets.actor.target_params)))
    new, _ = jax.jit(model.update)(nets, _batch(jax.random.PRNGKey(1)), jax.random.PRNGKey(2), jnp.int32(0))
    for part in ("actor", "global_critic", "local_critic"):
        old_t, new_p, new_t = (getattr(nets, part).target_params, getattr(new, part).params,
                               getattr(new, part).target_params)
        _tree_close(new_t, jax.tree.map(lambda t, p: (1 - config.tau) * t + config.tau * p, old_t, new_p),
                    rtol=1e-5, atol=1e-8)


def test_critic_target_uses_reward_and_discount():
    """A critic update on a batch with discount 0 regresses Q(S, A) toward the reward alone."""
    config, model = _model("ddpg", critic_lr=1e-2)
    nets = _nets("ddpg", critic_lr=1e-2)
    batch = _batch(jax.random.PRNGKey(1))._replace(discount=jnp.zeros(8), reward=jnp.full((8,), 3.0))
    update = jax.jit(model.update)
    for i in range(300):
        nets, metrics = update(nets, batch, jax.random.PRNGKey(i), jnp.int32(i))
    q = model.global_q(nets.global_critic.params, batch.obs, batch.action)
    np.testing.assert_allclose(q, 3.0, atol=0.1)


def test_twin_critics_and_delayed_actor():
    config, model = _model("dmddpg", twin_critics=True, policy_delay=2, target_noise=0.2)
    nets = _nets("dmddpg", twin_critics=True, policy_delay=2, target_noise=0.2)
    assert jax.tree.leaves(nets.global_critic.params)[0].shape[0] == 2
    assert jax.tree.leaves(nets.local_critic.params)[0].shape[:2] == (2, 2)
    batch = _batch(jax.random.PRNGKey(1))
    update = jax.jit(model.update)
    skipped, _ = update(nets, batch, jax.random.PRNGKey(2), jnp.int32(1))
    _tree_close(skipped.actor.params, nets.actor.params)       # odd step: no actor update
    _tree_close(skipped.global_critic.target_params, nets.global_critic.target_params)
    moved, _ = update(nets, batch, jax.random.PRNGKey(2), jnp.int32(2))
    assert not np.allclose(jax.tree.leaves(moved.actor.params)[0], jax.tree.leaves(nets.actor.params)[0])


def test_critic_layer_norm_adds_norm_layers_only_to_critics():
    plain = _nets("dmddpg")
    normed = _nets("dmddpg", critic_layer_norm=True)
    names = lambda tree: {"/".join(str(getattr(k, "key", k)) for k in path)
                          for path, _ in jax.tree_util.tree_flatten_with_path(tree)[0]}
    assert not any("norm_" in n for n in names(plain.global_critic.params))
    assert any("norm_" in n for n in names(normed.global_critic.params))
    assert names(normed.actor.params) == names(plain.actor.params)
    _, model = _model("dmddpg", critic_layer_norm=True)
    moved, metrics = jax.jit(model.update)(normed, _batch(jax.random.PRNGKey(1)), jax.random.PRNGKey(2),
                                           jnp.int32(2))
    assert all(np.isfinite(np.asarray(v)).all() for v in jax.tree.leaves(metrics))
    assert not np.allclose(jax.tree.leaves(moved.global_critic.params)[0],
                           jax.tree.leaves(normed.global_critic.params)[0])


def test_actor_learning_rate_decays_per_actor_update():
    config = _config(actor_lr=1e-3, policy_delay=2, actor_lr_decay_begin=1000,
                     actor_lr_decay_updates=2000, actor_lr_end_fraction=0.1)
    lr = actor_learning_rate(config)
    # The optimizer counts actor updates, one per policy_delay = 2 gradient updates.
    np.testing.assert_allclose([lr(c) for c in (0, 500, 1000, 1500, 5000)],
                               [1e-3, 1e-3, 0.55e-3, 1e-4, 1e-4], rtol=1e-5)
    # Exactly the constant before the decay, so that a late decay changes nothing until it begins.
    assert all(np.float32(lr(jnp.int32(c))) == np.float32(1e-3) for c in (0, 250, 500))
    assert actor_learning_rate(_config(actor_lr=1e-3)) == 1e-3
    for bad in (dict(actor_lr_end_fraction=0.0), dict(actor_lr_end_fraction=1.5),
                dict(actor_lr_decay_updates=-1), dict(actor_lr_decay_begin=-1)):
        with pytest.raises(ConfigError, match=next(iter(bad))):
            _config(**bad)
    # In the update itself: before the decay the same update bit for bit, past it a tenth as far.
    decay = dict(actor_lr_decay_begin=200, actor_lr_decay_updates=10, actor_lr_end_fraction=0.1)
    batch, key, step = _batch(jax.random.PRNGKey(1)), jax.random.PRNGKey(2), jnp.int32(2)

    def actor_move(count, **kw):
        _, model = _model("dmddpg", **kw)
        nets = _nets("dmddpg", **kw)
        at = optax.tree_utils.tree_set(nets.actor.opt_state, count=jnp.int32(count))
        nets = nets._replace(actor=nets.actor._replace(opt_state=at))
        moved, _ = jax.jit(model.update)(nets, batch, key, step)
        return jax.tree.map(lambda a, b: np.asarray(a - b), moved.actor.params, nets.actor.params)

    _tree_close(actor_move(100), actor_move(100, **decay), rtol=0, atol=0)
    # (float32 parameters of ~0.1 resolve a 1e-5 move to ~1e-3 of itself)
    _tree_close(jax.tree.map(lambda m: 0.1 * m, actor_move(1000)), actor_move(1000, **decay),
                rtol=5e-3, atol=1e-10)
