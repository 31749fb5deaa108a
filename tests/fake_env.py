"""A tiny JAX env with the project env's interface (two agents, 6 joints), for learner unit tests.

Six 'joints' move by 0.1·action toward a random target; agent 1 owns joints 1-3 and sees their
positions and targets, agent 2 joints 4-6. Global reward −|q − q*|², local rewards per joint group.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


class FakeState(NamedTuple):
    obs: jax.Array
    reward: jax.Array
    done: jax.Array
    info: dict
    metrics: dict
    q: jax.Array
    target: jax.Array
    t: jax.Array
    ep_return: jax.Array
    key: jax.Array


class FakeEnv:
    obs_size = 12
    action_size = 6
    agent_obs_indices = (np.array([0, 1, 2, 6, 7, 8]), np.array([3, 4, 5, 9, 10, 11]))
    agent_action_indices = ((0, 1, 2), (3, 4, 5))
    config: Any = None
    compiler_options = None  # XLA's defaults, as for the kinematic toy

    def __init__(self, max_episode_steps: int = 10):
        self.max_episode_steps = max_episode_steps

    def _fresh(self, key):
        k1, k2, key = jax.random.split(key, 3)
        q = jax.random.uniform(k1, (6,), minval=-0.5, maxval=0.5)
        target = jax.random.uniform(k2, (6,), minval=-0.5, maxval=0.5)
        return q, target, key

    def _metrics(self, dist_r, ep_return, t, success):
        z = jnp.zeros(())
        return {"reward/distance": dist_r, "episode_return": ep_return,
                "episode_length": t.astype(jnp.float32), "success": success, "collision": z,
                "out_of_workspace": z, "nan": z}

    def reset(self, key) -> FakeState:
        q, target, key = self._fresh(key)
        z = jnp.zeros(())
        obs = jnp.concatenate([q, target])
        info = {"next_obs": obs, "terminated": z, "truncated": z, "local_rewards": jnp.zeros(2)}
        return FakeState(obs, z, z, info, self._metrics(z, z, jnp.int32(0), z), q, target,
                         jnp.int32(0), z, key)

    def step(self, state: FakeState, action) -> FakeState:
        q = jnp.clip(state.q + 0.1 * action, -1.0, 1.0)
        err = (q - state.target) ** 2
        local = jnp.stack([-jnp.sum(err[:3]), -jnp.sum(err[3:])])
        success = (jnp.sum(err) < 0.01).astype(jnp.float32)
        reward = jnp.sum(local) + success
        t = state.t + 1
        ep_return = state.ep_return + reward
        truncated = (t >= self.max_episode_steps).astype(jnp.float32) * (1 - success)
        done = jnp.maximum(success, truncated)
        next_obs = jnp.concatenate([q, state.target])
        q0, target0, key = self._fresh(state.key)
        reset = done > 0
        q_new = jnp.where(reset, q0, q)
        target_new = jnp.where(reset, target0, state.target)
        info = {"next_obs": next_obs, "terminated": success, "truncated": truncated,
                "local_rewards": local}
        return FakeState(obs=jnp.concatenate([q_new, target_new]), reward=reward, done=done, info=info,
                         metrics=self._metrics(jnp.sum(local), ep_return, t, success), q=q_new,
                         target=target_new, t=jnp.where(reset, 0, t),
                         ep_return=jnp.where(reset, 0.0, ep_return), key=key)
