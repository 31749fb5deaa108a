"""One pure update for DMDDPG, MADDPG and DDPG, which differ only by configuration.

The three algorithms are one actor-critic update over an *agent layout* (how S and the action split
into agents) and one switch, ``use_local_critic``:

============  ==========================  ===========================  ===========================
algorithm     agents (layout)              critics                      actor i ascends
============  ==========================  ===========================  ===========================
DMDDPG        2: o_1 → a_1 = joints 1-3,   global Q(S, a_1, a_2) on R_g  Q(S, π(o)) + Q_i(o_i, π_i)
              o_2 → a_2 = joints 4-6       + local Q_i(o_i, a_i) on r_i  (Eq 16, Table 2 line 23)
MADDPG        same 2 agents                global Q(S, a_1, a_2) only    Q(S, π(o))  (Eq 3)
DDPG          1: S → all 6 joints          global Q(S, A) only           Q(S, π(S))  (Fig 12)
============  ==========================  ===========================  ===========================

Choices the paper leaves open, taken here:
- One centralized critic is shared by the agents. The agents share one global reward, so per-agent
  centralized critics (the MADDPG paper's form) would all fit the same target.
- The actor loss uses every agent's *current* policy action in Q(S, ·). Since θ_i moves only a_i,
  the joint loss −Q(S, π_1(o_1), π_2(o_2)) − Σ_i Q_i(o_i, π_i(o_i)) gives each agent exactly the
  per-agent gradient of Eq 16 with the other agents' actions held at their policies.
- Critics update before the actors on the same batch (Table 2: lines 13-17 before 18-23); targets
  soft-update after the actors (line 25).
TD3's twin critics (min of two targets, both for global and local critics), target policy smoothing
and a delayed actor, and n-step returns (in ``replay.sample``) are config fields, off in the paper preset.

Expert guidance (not in the paper; off in the paper preset): with ``bc_weight > 0`` the actor loss
gains a behaviour-cloning term  w(t) · mean_b m_b · ||π(o_b) − a*_b||²  where a*_b is the scripted
expert's action stored with every transition (``Batch.expert_action``), w(t) anneals linearly to 0
over ``bc_anneal_steps`` updates, and the optional Q-filter m_b = [Q(S_b, a*_b) > Q(S_b, π(o_b))]
(Nair et al. 2018, "Overcoming exploration ... with demonstrations") keeps only the labels the
global critic still rates above the policy's own action. Because the labels are computed on *every*
stored state, including those the learner itself visited, this is DAgger-like (Ross et al. 2011):
the teacher labels the student's state distribution, not only its own demonstrations. The expert
reads the env's internal state (servo targets, hole pose); the actor still sees only its
observation, so the trained policy runs without the expert at evaluation time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from mjx_assembly.agents.config import AgentConfig
from mjx_assembly.agents.networks import Actor, Critic, actor_logits
from mjx_assembly.agents.types import AgentLayout, Batch, NetState, Params
from mjx_assembly.names import (ACTION_PENALTY_KEY, ACTOR_KEY, BC_KEYS, CRITIC_GLOBAL_KEY,
                                CRITIC_LOCAL_KEY, Q_MEAN_KEY, SATURATION_PENALTY_KEY)


@dataclass(frozen=True)
class AlgorithmSpec:
    """What distinguishes the three algorithms."""

    multi_agent: bool
    """Two agents (position: joints 1-3, orientation: joints 4-6) or one agent on S with 6 actions."""

    use_local_critic: bool
    """Per-agent local critics Q_i(o_i, a_i) on the local rewards r_i, added to the actor loss."""


ALGORITHMS: dict[str, AlgorithmSpec] = {
    "dmddpg": AlgorithmSpec(multi_agent=True, use_local_critic=True),
    "maddpg": AlgorithmSpec(multi_agent=True, use_local_critic=False),
    "ddpg": AlgorithmSpec(multi_agent=False, use_local_critic=False),
}


def make_layout(multi_agent: bool, agent_obs_indices, agent_action_indices) -> AgentLayout:
    """Agent layout from the env's partition (multi-agent) or one agent seeing every entry of S
    that an agent observes."""
    if multi_agent:
        obs_sets = [np.asarray(ix, np.int32) for ix in agent_obs_indices]
        act_sets = [np.asarray(ix, np.int32) for ix in agent_action_indices]
    else:
        # The union, not all of S: entries no agent observes are the global critic's alone.
        obs_sets = [np.unique(np.concatenate([np.asarray(ix, np.int32) for ix in agent_obs_indices]))]
        act_sets = [np.concatenate([np.asarray(ix, np.int32) for ix in agent_action_indices])]
    width = max(len(ix) for ix in obs_sets)
    obs_indices = np.zeros((len(obs_sets), width), np.int32)
    obs_mask = np.zeros((len(obs_sets), width), np.float32)
    for i, ix in enumerate(obs_sets):
        obs_indices[i, :len(ix)] = ix
        obs_mask[i, :len(ix)] = 1.0
    if len({len(ix) for ix in act_sets}) != 1:
        raise ValueError("all agents must have the same number of actions")
    return AgentLayout(obs_indices, obs_mask, np.stack(act_sets))


def layout_for_env(algo: str, env) -> AgentLayout:
    return make_layout(ALGORITHMS[algo].multi_agent, env.agent_obs_indices,
                       env.agent_action_indices)


# --- splitting and joining the agents ------------------------------------------------------------

def agent_obs(layout: AgentLayout, obs: jax.Array) -> jax.Array:
    """S [..., S] → padded per-agent observations [..., A, O]."""
    return obs[..., layout.obs_indices] * layout.obs_mask


def agent_actions(layout: AgentLayout, action: jax.Array) -> jax.Array:
    """Joint env action [..., 6] → per-agent actions [..., A, D]."""
    return action[..., layout.action_indices]


def joint_action(layout: AgentLayout, per_agent: jax.Array, action_size: int) -> jax.Array:
    """Per-agent actions [..., A, D] → joint env action [..., action_size]."""
    flat = per_agent.reshape(per_agent.shape[:-2] + (-1,))
    out = jnp.zeros(per_agent.shape[:-2] + (action_size,), per_agent.dtype)
    return out.at[..., layout.action_indices.reshape(-1)].set(flat)


# --- networks with explicit agent / critic axes --------------------------------------------------

class Nets(NamedTuple):
    actor: NetState
    global_critic: NetState
    local_critic: NetState


class Model(NamedTuple):
    """Pure functions over stacked parameters; built once per config by ``make_model``."""

    init: Callable[[jax.Array], Nets]
    policy: Callable[[Params, jax.Array], jax.Array]        # (actor params, S[..., S]) → A[..., 6]
    global_q: Callable[[Params, jax.Array, jax.Array], jax.Array]  # → [C, ...]
    local_q: Callable[[Params, jax.Array, jax.Array], jax.Array]   # (params, S, A) → [C, ..., A]
    actor_loss_terms: Callable[[Params, Params, Params, jax.Array], tuple[jax.Array, jax.Array]]
    # (actor params, global critic params, obs, expert action) → (BC loss, share kept by the Q-filter)
    bc_terms: Callable[[Params, Params, jax.Array, jax.Array], tuple[jax.Array, jax.Array]]
    # (actor, global, local critic params, batch, update step) → (total actor loss, metrics)
    actor_loss: Callable[[Params, Params, Params, Batch, jax.Array], tuple[jax.Array, dict]]
    update: Callable[[Nets, Batch, jax.Array, jax.Array], tuple[Nets, dict]]
    layout: AgentLayout
    use_local_critic: bool


def soft_update(target: Params, online: Params, tau: float) -> Params:
    """θ' ← τ θ + (1 − τ) θ' (Table 2 lines 17 and 25)."""
    return jax.tree.map(lambda t, o: (1.0 - tau) * t + tau * o, target, online)


def _optimizer(lr: float | optax.Schedule, max_grad_norm: float) -> optax.GradientTransformation:
    if max_grad_norm > 0:
        return optax.chain(optax.clip_by_global_norm(max_grad_norm), optax.adam(lr))
    return optax.adam(lr)


def actor_learning_rate(config: AgentConfig) -> float | optax.Schedule:
    """``actor_lr``, or its linear decay as a function of the actor optimizer's own count. That
    count advances once per actor update, i.e. every ``policy_delay`` gradient updates, so the
    config's gradient-update counts are divided by it. A constant stays a float, so that the
    optimizer state of a run without the decay keeps its structure (and its checkpoints). Before
    the decay the rate is ``actor_lr`` times exactly 1, so a run with a late decay repeats the
    constant-rate run's updates bit for bit until it begins (optax's linear schedule computes
    (init − end)·1 + end, which float32 need not round back to init)."""
    if config.actor_lr_decay_updates <= 0:
        return config.actor_lr
    begin = -(-config.actor_lr_decay_begin // config.policy_delay)
    steps = -(-config.actor_lr_decay_updates // config.policy_delay)   # >= 1: the updates are > 0
    drop = 1.0 - config.actor_lr_end_fraction

    def schedule(count: jax.Array) -> jax.Array:
        progress = jnp.clip((count - begin) / steps, 0.0, 1.0)
        return config.actor_lr * (1.0 - drop * progress)

    return schedule


def make_model(config: AgentConfig, layout: AgentLayout, obs_size: int, action_size: int) -> Model:
    """Build the networks and the update for ``config.algo`` on ``layout``."""
    spec = ALGORITHMS[config.algo]
    use_local = spec.use_local_critic
    n_agents, obs_dim, act_dim = layout.num_agents, layout.agent_obs_size, layout.agent_action_size
    n_critics = 2 if config.twin_critics else 1
    actor_net = Actor(action_size=act_dim, hidden_width=config.hidden_width)
    critic_net = Critic(hidden_width=config.hidden_width, layer_norm=config.critic_layer_norm)
    actor_opt = _optimizer(actor_learning_rate(config), config.max_grad_norm)
    critic_opt = _optimizer(config.critic_lr, config.max_grad_norm)

    # Parameter stacks: actors [A], global critics [C], local critics [C, A].
    actor_apply = jax.vmap(actor_net.apply, in_axes=(0, -2), out_axes=-2)
    global_apply = jax.vmap(critic_net.apply, in_axes=(0, None, None))
    local_apply = jax.vmap(jax.vmap(critic_net.apply, in_axes=(0, -2, -2), out_axes=-1),
                           in_axes=(0, None, None))

    def init(key: jax.Array) -> Nets:
        ka, kg, kl = jax.random.split(key, 3)
        actor_params = jax.vmap(actor_net.init, in_axes=(0, None))(
            jax.random.split(ka, n_agents), jnp.zeros((obs_dim,)))
        g_params = jax.vmap(critic_net.init, in_axes=(0, None, None))(
            jax.random.split(kg, n_critics), jnp.zeros((obs_size,)), jnp.zeros((action_size,)))
        nets = [NetState(actor_params, actor_params, actor_opt.init(actor_params)),
                NetState(g_params, g_params, critic_opt.init(g_params))]
        if use_local:
            keys = jax.random.split(kl, n_critics * n_agents).reshape(n_critics, n_agents, -1)
            l_params = jax.vmap(jax.vmap(critic_net.init, in_axes=(0, None, None)),
                                in_axes=(0, None, None))(keys, jnp.zeros((obs_dim,)), jnp.zeros((act_dim,)))
            nets.append(NetState(l_params, l_params, critic_opt.init(l_params)))
        else:
            nets.append(NetState({}, {}, ()))
        return Nets(*nets)

    logits_apply = jax.vmap(actor_logits, in_axes=(0, -2), out_axes=-2)

    def policy(actor_params: Params, obs: jax.Array) -> jax.Array:
        return joint_action(layout, actor_apply(actor_params, agent_obs(layout, obs)), action_size)

    def global_q(params: Params, obs: jax.Array, action: jax.Array) -> jax.Array:
        return global_apply(params, obs, action)

    def local_q(params: Params, obs: jax.Array, action: jax.Array) -> jax.Array:
        return local_apply(params, agent_obs(layout, obs), agent_actions(layout, action))

    def actor_loss_terms(actor_params, g_params, l_params, obs):
        """(−mean Q(S, π(o)), −mean Σ_i Q_i(o_i, π_i(o_i))): the two critic paths of Eq 16.

        Only the first critic of a twin pair drives the actor (TD3)."""
        action = policy(actor_params, obs)
        global_term = -jnp.mean(global_q(g_params, obs, action)[0])
        if not use_local:
            return global_term, jnp.zeros(())
        local_term = -jnp.mean(jnp.sum(local_q(l_params, obs, action)[0], axis=-1))
        return global_term, local_term

    def bc_terms(actor_params, g_params, obs, expert_action):
        """(mean_b m_b ||π(o_b) − a*_b||², mean_b m_b): behaviour cloning toward the expert's labels.

        m_b is 1 everywhere without the Q-filter; with it, 1 where the (first) global critic rates the
        expert's action above the policy's, Q(S, a*) > Q(S, π(o)). The mask carries no gradient."""
        action = policy(actor_params, obs)
        sq_err = jnp.sum((action - expert_action) ** 2, axis=-1)
        if config.bc_q_filter:
            q_expert = global_q(g_params, obs, expert_action)[0]
            q_policy = global_q(g_params, obs, action)[0]
            mask = jax.lax.stop_gradient((q_expert > q_policy).astype(sq_err.dtype))
        else:
            mask = jnp.ones_like(sq_err)
        return jnp.mean(mask * sq_err), jnp.mean(mask)

    def bc_weight_at(step):
        """w(t): ``bc_weight``, annealed linearly to 0 over ``bc_anneal_steps`` updates (0: constant)."""
        if config.bc_anneal_steps <= 0:
            return jnp.asarray(config.bc_weight, jnp.float32)
        frac = jnp.clip(1.0 - step.astype(jnp.float32) / config.bc_anneal_steps, 0.0, 1.0)
        return config.bc_weight * frac

    def actor_loss(actor_params, g_params, l_params, batch: Batch, step):
        """Eq 16's critic paths (optionally normalized by their own scale) + the weighted BC term."""
        g_term, l_term = actor_loss_terms(actor_params, g_params, l_params, batch.obs)
        rl = g_term + config.local_critic_weight * l_term
        metrics = {}
        if config.bc_q_normalize:
            # TD3+BC (Fujimoto & Gu 2021): divide the Q term by its own magnitude so that the BC
            # weight means the same thing whatever the scale of the returns (which moves by 100x
            # between the paper's reward and a shaped one).
            scale = jax.lax.stop_gradient(jnp.abs(g_term) + config.local_critic_weight * jnp.abs(l_term))
            rl = rl / jnp.maximum(scale, 1e-3)
        loss = rl
        if config.saturation_penalty > 0:
            # Only logits beyond ±1.5 (|a| > 0.905) pay: moderate actions stay free, saturated ones
            # are pulled back even where the tanh passes no gradient.
            logits = logits_apply(actor_params, agent_obs(layout, batch.obs))
            excess = jnp.maximum(jnp.abs(logits) - 1.5, 0.0)
            saturation = jnp.mean(jnp.sum(excess ** 2, axis=(-2, -1)))
            loss = loss + config.saturation_penalty * saturation
            metrics[SATURATION_PENALTY_KEY] = saturation
        if config.action_penalty > 0:
            penalty = jnp.mean(jnp.sum(policy(actor_params, batch.obs) ** 2, axis=-1))
            loss = loss + config.action_penalty * penalty
            metrics[ACTION_PENALTY_KEY] = penalty
        if config.bc_weight > 0:
            if batch.expert_action is None:
                raise ValueError("bc_weight > 0 needs expert labels in the batch (Batch.expert_action)")
            bc, kept = bc_terms(actor_params, g_params, batch.obs, batch.expert_action)
            w = bc_weight_at(step)
            loss = loss + w * bc
            metrics.update(zip(BC_KEYS, (bc, w, kept)))
        return loss, metrics

    def target_action(actor_target, obs, key):
        action = policy(actor_target, obs)
        if config.target_noise > 0:
            noise = jnp.clip(config.target_noise * jax.random.normal(key, action.shape),
                             -config.target_noise_clip, config.target_noise_clip)
            action = jnp.clip(action + noise, -1.0, 1.0)
        return action

    def update(nets: Nets, batch: Batch, key: jax.Array, step: jax.Array) -> tuple[Nets, dict]:
        """One gradient step of all critics, then (every ``policy_delay`` steps) actors + targets."""
        actor, gcrit, lcrit = nets
        next_action = target_action(actor.target_params, batch.next_obs, key)

        # Global critic on the global reward (Table 2 lines 13-16).
        q_next = jnp.min(global_q(gcrit.target_params, batch.next_obs, next_action), axis=0)
        y_global = jax.lax.stop_gradient(batch.reward + batch.discount * q_next)

        def global_loss(p):
            q = global_q(p, batch.obs, batch.action)
            return jnp.mean(jnp.sum((q - y_global) ** 2, axis=0)), q

        (g_loss, q_pred), g_grad = jax.value_and_grad(global_loss, has_aux=True)(gcrit.params)
        g_upd, g_opt = critic_opt.update(g_grad, gcrit.opt_state, gcrit.params)
        gcrit = gcrit._replace(params=optax.apply_updates(gcrit.params, g_upd), opt_state=g_opt)
        metrics = {CRITIC_GLOBAL_KEY: g_loss / n_critics, Q_MEAN_KEY: jnp.mean(q_pred[0])}

        # Local critics on the local rewards (Eq 14-15, Table 2 lines 20-22).
        if use_local:
            # The env reports one local reward per *env* agent; a layout of A agents uses the first A.
            r_local = batch.local_rewards[..., :n_agents]
            lq_next = jnp.min(local_q(lcrit.target_params, batch.next_obs, next_action), axis=0)
            y_local = jax.lax.stop_gradient(r_local + batch.discount[:, None] * lq_next)

            def local_loss(p):
                q = local_q(p, batch.obs, batch.action)
                return jnp.mean(jnp.sum((q - y_local) ** 2, axis=(0, 2)))

            l_loss, l_grad = jax.value_and_grad(local_loss)(lcrit.params)
            l_upd, l_opt = critic_opt.update(l_grad, lcrit.opt_state, lcrit.params)
            lcrit = lcrit._replace(params=optax.apply_updates(lcrit.params, l_upd), opt_state=l_opt)
            metrics[CRITIC_LOCAL_KEY] = l_loss / (n_critics * n_agents)
        else:
            metrics[CRITIC_LOCAL_KEY] = jnp.zeros(())

        def actor_step(actor, gcrit, lcrit):
            def loss(p):
                return actor_loss(p, gcrit.params, lcrit.params, batch, step)

            (a_loss, bc_metrics), a_grad = jax.value_and_grad(loss, has_aux=True)(actor.params)
            a_upd, a_opt = actor_opt.update(a_grad, actor.opt_state, actor.params)
            actor = actor._replace(params=optax.apply_updates(actor.params, a_upd), opt_state=a_opt)
            tau = config.tau
            actor = actor._replace(target_params=soft_update(actor.target_params, actor.params, tau))
            gcrit = gcrit._replace(target_params=soft_update(gcrit.target_params, gcrit.params, tau))
            lcrit = lcrit._replace(target_params=soft_update(lcrit.target_params, lcrit.params, tau))
            return actor, gcrit, lcrit, (a_loss, bc_metrics)

        if config.policy_delay > 1:
            def skip(actor, gcrit, lcrit):
                shapes = jax.eval_shape(actor_step, actor, gcrit, lcrit)[3]
                return actor, gcrit, lcrit, jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), shapes)
            actor, gcrit, lcrit, (a_loss, bc_metrics) = jax.lax.cond(
                step % config.policy_delay == 0, actor_step, skip, actor, gcrit, lcrit)
        else:
            actor, gcrit, lcrit, (a_loss, bc_metrics) = actor_step(actor, gcrit, lcrit)
        metrics[ACTOR_KEY] = a_loss
        metrics.update(bc_metrics)
        return Nets(actor, gcrit, lcrit), metrics

    return Model(init=init, policy=policy, global_q=global_q, local_q=local_q,
                 actor_loss_terms=actor_loss_terms, bc_terms=bc_terms, actor_loss=actor_loss,
                 update=update, layout=layout,
                 use_local_critic=use_local)
