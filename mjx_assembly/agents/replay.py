"""On-device replay: a time-major ring buffer of all envs' transitions, in pure JAX.

Why our own and not flashbax: (1) the layout we want is ``[T, E, ...]`` — one slot per vector
step holding every env — so that adding a step is one ``dynamic_update_slice`` with no scatter,
n-step returns are a gather of consecutive slots of the same env, and the env axis E is the axis
that gets sharded over devices exactly like the env state; (2) the state is a NamedTuple
of plain arrays, which orbax saves and restores as is and ``vmap`` over seeds batches for free;
(3) it is ~80 lines we test directly, and not one more dependency for the GPU images. Flashbax's
flat/item buffers would do the same job but hide the layout and add a package.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_assembly.agents.types import Batch, ReplayState, Transition


def init(example: Transition, capacity: int) -> ReplayState:
    """Empty buffer with ``capacity`` slots; ``example`` is one vector step (leaves [E, ...])."""
    data = jax.tree.map(lambda x: jnp.zeros((capacity,) + x.shape, x.dtype), example)
    return ReplayState(data=data, insert_pos=jnp.int32(0), size=jnp.int32(0))


def capacity(state: ReplayState) -> int:
    return int(state.data.reward.shape[0])


def add(state: ReplayState, step: Transition) -> ReplayState:
    """Write one vector step (leaves [E, ...]) into the next slot, overwriting the oldest when full."""
    cap = capacity(state)
    data = jax.tree.map(
        lambda buf, x: jax.lax.dynamic_update_index_in_dim(buf, x.astype(buf.dtype), state.insert_pos, 0),
        state.data, step)
    return ReplayState(data=data, insert_pos=(state.insert_pos + 1) % cap,
                       size=jnp.minimum(state.size + 1, cap))


def sample(state: ReplayState, key: jax.Array, batch_size: int, gamma: float,
           n_step: int = 1) -> Batch:
    """Uniform sample of ``batch_size`` (slot, env) pairs as n-step transitions.

    For n_step > 1 the rewards of up to n consecutive steps of the same env are summed with
    discount γ^k, stopping at the first step whose ``done`` is set; the target then bootstraps from
    that step's ``next_obs`` with discount γ^k·(1 − terminated). Only starts whose n − 1 successors
    are already written are drawn, so a start never reads an unwritten or overwritten slot. Call
    only once ``size >= n_step`` (the trainer's warm-up guarantees it).
    """
    cap = capacity(state)
    num_envs = state.data.reward.shape[1]
    t_key, e_key = jax.random.split(key)
    valid = jnp.maximum(state.size - (n_step - 1), 1)
    oldest = (state.insert_pos - state.size) % cap
    # Offsets from the oldest slot, so the draw is uniform over valid starts whether or not the
    # buffer has wrapped.
    offset = jax.random.randint(t_key, (batch_size,), 0, valid)
    env = jax.random.randint(e_key, (batch_size,), 0, num_envs)
    d = state.data

    def at(k: int) -> jax.Array:  # physical slot of the k-th step after each start
        return (oldest + offset + k) % cap

    t0 = at(0)
    obs = d.obs[t0, env]
    action = d.action[t0, env]
    reward = jnp.zeros((batch_size,), jnp.float32)
    local = jnp.zeros((batch_size,) + d.local_rewards.shape[2:], jnp.float32)
    next_obs = d.next_obs[t0, env]
    terminated = jnp.zeros((batch_size,), jnp.float32)
    alive = jnp.ones((batch_size,), jnp.float32)   # 1 until an episode end was passed
    scale = jnp.ones((batch_size,), jnp.float32)   # γ^k for the k-th reward
    for k in range(n_step):  # n_step is a small static int: unrolled
        t = at(k)
        reward = reward + alive * scale * d.reward[t, env]
        local = local + (alive * scale)[:, None] * d.local_rewards[t, env]
        take = alive[:, None]
        next_obs = take * d.next_obs[t, env] + (1 - take) * next_obs
        terminated = alive * d.terminated[t, env] + (1 - alive) * terminated
        scale = scale * jnp.where(alive > 0, gamma, 1.0)
        alive = alive * (1 - d.done[t, env])
    return Batch(obs=obs, action=action, reward=reward, local_rewards=local, next_obs=next_obs,
                 discount=scale * (1 - terminated),
                 expert_action=None if d.expert_action is None else d.expert_action[t0, env])
