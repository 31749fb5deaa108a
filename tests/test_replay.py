"""The time-major ring buffer: wrap-around, uniform valid sampling, n-step returns."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from mjx_assembly.agents import replay
from mjx_assembly.agents.types import Transition

E = 3  # envs


def _step(t: int, done_every: int = 0, terminal: bool = False) -> Transition:
    """Vector step t: every value encodes (t, env) so sampled rows can be traced back."""
    env = jnp.arange(E, dtype=jnp.float32)
    tag = t * 10.0 + env
    done = jnp.full((E,), float(done_every > 0 and (t + 1) % done_every == 0))
    return Transition(obs=tag[:, None] * jnp.ones((E, 2)), action=jnp.zeros((E, 6)) + tag[:, None],
                      reward=jnp.ones(E), local_rewards=jnp.ones((E, 2)) * 2,
                      next_obs=(tag + 10.0)[:, None] * jnp.ones((E, 2)),
                      terminated=done * float(terminal), done=done)


def test_wraps_around_and_keeps_newest():
    rb = replay.init(_step(0), capacity=4)
    add = jax.jit(replay.add)
    for t in range(6):
        rb = add(rb, _step(t))
    assert int(rb.size) == 4 and int(rb.insert_pos) == 2
    # Slots 0, 1 were overwritten by steps 4, 5; slots 2, 3 still hold steps 2, 3.
    np.testing.assert_array_equal(rb.data.obs[:, 0, 0], [40.0, 50.0, 20.0, 30.0])
    np.testing.assert_array_equal(rb.data.obs[0, :, 0], [40.0, 41.0, 42.0])
    for t in range(6, 11):
        rb = add(rb, _step(t))
    assert int(rb.size) == 4 and int(rb.insert_pos) == 3
    np.testing.assert_array_equal(np.sort(rb.data.obs[:, 0, 0]), [70.0, 80.0, 90.0, 100.0])


def test_samples_only_written_steps_uniformly():
    rb = replay.init(_step(0), capacity=8)
    add = jax.jit(replay.add)
    for t in range(3):  # partly filled
        rb = add(rb, _step(t))
    batch = replay.sample(rb, jax.random.PRNGKey(0), 3000, gamma=0.9)
    tags = np.asarray(batch.obs[:, 0])
    assert set(np.unique(tags)) == {t * 10.0 + e for t in range(3) for e in range(E)}
    counts = np.unique(tags, return_counts=True)[1]
    assert counts.min() > 3000 / 9 * 0.7  # roughly uniform
    np.testing.assert_array_equal(batch.next_obs[:, 0], tags + 10.0)
    np.testing.assert_allclose(batch.discount, 0.9)
    # Wrapped: only the newest 8 steps appear.
    for t in range(3, 13):
        rb = add(rb, _step(t))
    tags = np.asarray(replay.sample(rb, jax.random.PRNGKey(1), 2000, gamma=0.9).obs[:, 0])
    assert tags.min() >= 50.0 and tags.max() <= 122.0


def test_n_step_sums_rewards_and_stops_at_episode_end():
    gamma = 0.5
    rb = replay.init(_step(0), capacity=16)
    add = jax.jit(replay.add)
    for t in range(12):  # episodes of 4 steps that end with termination
        rb = add(rb, _step(t, done_every=4, terminal=True))
    batch = replay.sample(rb, jax.random.PRNGKey(0), 512, gamma=gamma, n_step=3)
    t0 = np.asarray(batch.obs[:, 0]) // 10
    pos = t0 % 4  # position of the start within its episode
    k = np.minimum(3, 4 - pos)  # steps summed before the episode ends or n is reached
    expected_reward = (1 - gamma ** k) / (1 - gamma)
    np.testing.assert_allclose(batch.reward, expected_reward, rtol=1e-6)
    np.testing.assert_allclose(batch.local_rewards[:, 0], 2 * expected_reward, rtol=1e-6)
    ends = (pos + k) == 4  # reached the terminal step: no bootstrap
    np.testing.assert_allclose(batch.discount, np.where(ends, 0.0, gamma ** k), rtol=1e-6)
    np.testing.assert_array_equal(batch.next_obs[:, 0] // 10, t0 + k)
    # No start whose 3-step window would run past the newest written step.
    assert t0.max() <= 9
