"""The hole anywhere the arm reaches it (issue 18, item 7): a tilt about any horizontal axis, a
height range, and a round hole whose yaw about its own axis reaches no policy."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_assembly import ConfigError, EnvConfig, make_env
from mjx_assembly.env import kinematics
from mjx_assembly.eval.config import eval_env_config

KEYS = jax.random.split(jax.random.PRNGKey(0), 512)


def _draw(**settings):
    env = make_env(EnvConfig(backend="kinematic", **settings))
    return jax.jit(jax.vmap(env.sample_hole))(KEYS)


def _poses(**settings):
    pos, quat = _draw(**settings)
    return np.asarray(pos), np.asarray(jax.vmap(kinematics.quaternion_to_rotation)(quat))


def test_tilt_about_any_horizontal_axis_and_a_height_range():
    tilt = math.radians(30.0)
    pos, rot = _poses(hole_tilt=tilt, hole_tilt_axis_range=math.pi, hole_height_range=0.05)
    axis = rot[:, :, 2]                                   # the hole axis in the world
    np.testing.assert_allclose(np.arccos(np.clip(axis[:, 2], -1, 1)), tilt, atol=1e-5)
    # The axis leans towards every side: its horizontal direction covers the circle.
    lean = np.degrees(np.arctan2(axis[:, 1], axis[:, 0]))
    counts, _ = np.histogram(lean, bins=8, range=(-180, 180))
    assert counts.min() > 512 / 8 * 0.6, counts
    z = pos[:, 2] - EnvConfig().hole_pos[2]
    assert np.abs(z).max() <= 0.05 + 1e-6 and z.min() < -0.04 and z.max() > 0.04
    np.testing.assert_allclose(pos[:, :2], np.tile(EnvConfig().hole_pos[:2], (512, 1)), atol=1e-7)


def test_without_the_new_ranges_the_poses_are_the_paper_experiments_bit_for_bit():
    """Sec 5.3's draws (a tilt about x, a shift in the working plane) as the env drew them before
    the tilt axis and the height existed: the same keys give the same bits."""
    settings = dict(hole_pos_range=(0.1, 0.1), hole_tilt=0.35, hole_tilt_range=0.48, hole_yaw_range=0.2)
    pos, quat = _draw(**settings)

    def reference(key):
        c = EnvConfig(**settings)
        k_pos, k_tilt, k_yaw = jax.random.split(key, 3)
        shift = jax.random.uniform(k_pos, (2,), minval=-1.0, maxval=1.0) * jnp.asarray(c.hole_pos_range)
        p = jnp.asarray(c.hole_pos, jnp.float32) + jnp.concatenate([shift, jnp.zeros(1)])
        t = c.hole_tilt + c.hole_tilt_range * jax.random.uniform(k_tilt, (), minval=-1.0, maxval=1.0)
        y = c.hole_yaw_range * jax.random.uniform(k_yaw, (), minval=-1.0, maxval=1.0)
        q = kinematics.quaternion_multiply(kinematics.axis_angle_quaternion([1.0, 0.0, 0.0], t),
                                           kinematics.axis_angle_quaternion([0.0, 0.0, 1.0], y))
        return p, q

    ref_pos, ref_quat = jax.jit(jax.vmap(reference))(KEYS)
    np.testing.assert_array_equal(np.asarray(pos), np.asarray(ref_pos))
    np.testing.assert_array_equal(np.asarray(quat), np.asarray(ref_quat))


def test_swing_keeps_the_axis_and_drops_the_twist():
    keys = jax.random.split(jax.random.PRNGKey(1), 64)
    quats = jax.vmap(lambda k: jax.random.normal(k, (4,)))(keys)
    quats = quats * jnp.sign(quats[:, :1]) / jnp.linalg.norm(quats, axis=1, keepdims=True)
    rot = jax.vmap(kinematics.quaternion_to_rotation)(quats)
    keep = np.asarray(rot[:, 2, 2]) > -0.9                 # away from the axis pointing down
    swing = jax.vmap(kinematics.quaternion_to_rotation)(jax.vmap(kinematics.swing_quaternion)(quats))
    np.testing.assert_allclose(swing[keep][:, :, 2], rot[keep][:, :, 2], atol=2e-6)
    # The rest, swing^T R, turns about z only: a twist.
    twist = np.einsum("nji,njk->nik", np.asarray(swing), np.asarray(rot))[keep]
    np.testing.assert_allclose(twist[:, 2, :], np.tile([0.0, 0.0, 1.0], (keep.sum(), 1)), atol=2e-6)
    # A tilt about a horizontal axis has no twist: the swing is the tilt itself.
    tilt = kinematics.axis_angle_quaternion(jnp.array([0.6, 0.8, 0.0]), 0.7)
    np.testing.assert_allclose(kinematics.swing_quaternion(tilt), tilt, atol=1e-6)


@pytest.mark.parametrize("task", ["round", "square"])
def test_round_yaw_invariant_hides_the_yaw_of_the_round_hole_only(task):
    """The same start, the same actions: with a yaw about the hole's own axis, the round hole's
    episode is the one without it (observations, rewards, outcome); the square hole's is not."""
    env = make_env(EnvConfig(backend="kinematic", task=task, round_yaw_invariant=True, hole_tilt=0.5,
                             max_episode_steps=30))
    pos, tilt = env.sample_hole(jax.random.PRNGKey(0))
    yawed = kinematics.quaternion_multiply(tilt, kinematics.axis_angle_quaternion([0.0, 0.0, 1.0], 0.4))
    actions = jax.random.uniform(jax.random.PRNGKey(2), (30, env.action_size), minval=-1, maxval=1)

    @jax.jit
    def episode(quat):
        state = env.reset_with_hole(jax.random.PRNGKey(3), pos, quat)
        def one(s, a):
            s = env.step(s, a)
            return s, (s.obs, s.reward)
        return jax.lax.scan(one, state, actions)[1]

    (obs_a, rew_a), (obs_b, rew_b) = episode(tilt), episode(yawed)
    if task == "round":
        np.testing.assert_allclose(obs_a, obs_b, atol=2e-5)
        np.testing.assert_allclose(rew_a, rew_b, rtol=1e-4, atol=1e-4)
    else:
        assert np.abs(np.asarray(obs_a) - np.asarray(obs_b)).max() > 0.01


def test_tilt_axis_range_is_validated():
    with pytest.raises(ConfigError, match="hole_tilt_axis_range must lie in"):
        EnvConfig(hole_tilt_axis_range=4.0)
    with pytest.raises(ConfigError, match="hole_height_range"):
        EnvConfig(hole_height_range=-0.01)


def test_the_paper_experiments_drop_the_training_pose_ranges():
    """A run trained on the wide pose set is evaluated at Sec 5.3's poses unless asked otherwise."""
    trained = EnvConfig(hole_height_range=0.05, hole_tilt_axis_range=math.pi, hole_yaw_range=0.17,
                        hole_tilt_range=0.48, round_yaw_invariant=True, task="round")
    for experiment in (1, 4):
        cfg = eval_env_config(trained, experiment)
        assert (cfg.hole_height_range, cfg.hole_tilt_axis_range, cfg.hole_yaw_range, cfg.hole_tilt_range) == (0, 0, 0, 0)
        assert cfg.round_yaw_invariant   # shapes what the policy sees: kept as trained
    kept = eval_env_config(trained, 1, paper_conditions=False)
    assert kept.hole_height_range == 0.05 and kept.hole_tilt_axis_range == math.pi
