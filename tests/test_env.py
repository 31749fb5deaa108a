"""The env: MJX against C MuJoCo, State shapes, bad input, blow-ups, episode ends, collision test."""

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from mjx_assembly import ConfigError, EnvConfig, make_env
from mjx_assembly.expert import make_expert


@pytest.fixture(scope="module")
def kin_env():
    return make_env("square", backend="kinematic", max_episode_steps=200)


@pytest.fixture(scope="module")
def mjx_env():
    return make_env("square")


@pytest.fixture(scope="module")
def mjx_step(mjx_env):
    return jax.jit(jax.vmap(mjx_env.step))


def _aligned_qpos(env, depth):
    """Joint angles with the tip ``depth`` m inside the bore, from a kinematic expert rollout."""
    kin = make_env(env.config.task, backend="kinematic", success_depth=depth, max_episode_steps=200)
    policy = make_expert(kin)
    state = kin.reset(jax.random.PRNGKey(0))
    step = jax.jit(lambda s: kin.step(s, policy(s)))
    for _ in range(200):
        target = state.info["target"]
        state = step(state)
        if float(state.done):
            return np.asarray(target, np.float64)
    raise AssertionError("kinematic expert did not reach depth")


def test_bad_inputs():
    with pytest.raises(ConfigError, match="task"):
        make_env("hexagon")
    with pytest.raises(ConfigError, match="lambda_z"):
        make_env("square", lambda_z=1.5)
    with pytest.raises(ConfigError, match="physics_dt"):
        make_env("square", physics_dt=0.003)
    with pytest.raises(TypeError, match="no_such_field"):
        make_env("square", no_such_field=1)
    with pytest.raises(ConfigError, match="success_depth"):
        EnvConfig(success_depth=0.2)


def test_state_shapes_and_dtypes_vmapped(kin_env):
    n = 3
    reset = jax.jit(jax.vmap(kin_env.reset))
    step = jax.jit(jax.vmap(kin_env.step))
    state = reset(jax.random.split(jax.random.PRNGKey(0), n))
    state = step(state, jnp.zeros((n, 6)))
    assert state.obs.shape == (n, kin_env.obs_size) == (n, 15)
    assert state.obs.dtype == jnp.float32
    assert state.reward.shape == state.done.shape == (n,)
    assert state.info["next_obs"].shape == (n, 15)
    assert state.info["local_rewards"].shape == (n, 2)
    for name, value in state.metrics.items():
        assert value.shape == (n,) and value.dtype == jnp.float32, name
    o1, o2 = kin_env.agent_obs_indices
    assert o1.tolist() == list(range(7)) and o2.tolist() == list(range(7, 15))
    for term in ("R_g", "R_F", "R_workspace", "R_theta", "R_1", "R_2", "shaping"):
        assert f"reward/{term}" in state.metrics
    # Reward is exactly the sum of the logged terms.
    total = sum(state.metrics[f"reward/{t}"] for t in ("R_g", "R_F", "R_workspace", "R_theta", "R_1",
                                                         "R_2", "shaping"))
    np.testing.assert_allclose(total, state.reward, rtol=1e-6)


def test_observation_extras():
    env = make_env("round", backend="kinematic", obs_joint_angles=True, obs_relative_pose=True)
    assert env.obs_size == 15 + 6 + 12
    o1, o2 = env.agent_obs_indices
    joints = env.obs_layout["joint_angles"]
    assert set(joints) <= set(o1) and set(joints) <= set(o2)
    state = env.reset(jax.random.PRNGKey(0))
    np.testing.assert_allclose(state.obs[env.obs_layout["tip_in_hole"]], [0.0, 0.1, 0.34], atol=1e-5)
    np.testing.assert_allclose(state.obs[env.obs_layout["tip_in_hole_fine"]],
                               np.tanh(np.array([0.0, 0.1, 0.34]) / 0.005), atol=1e-5)
    assert set(env.obs_layout["rotation_error"]) <= set(o2)


def test_nan_action_is_clipped_and_counted(kin_env):
    state = kin_env.reset(jax.random.PRNGKey(0))
    out = kin_env.step(state, jnp.array([jnp.nan, 5.0, -5.0, 0.0, 0.0, jnp.inf]))
    assert float(out.metrics["nan_action"]) == 1.0
    step = np.asarray(out.info["target"] - state.info["target"])
    np.testing.assert_allclose(step, [0, math.radians(3), -math.radians(3), 0, 0, 0], atol=1e-6)
    assert np.all(np.isfinite(np.asarray(out.obs)))


def test_truncation_is_not_termination():
    env = make_env("square", backend="kinematic", max_episode_steps=3)
    state = env.reset(jax.random.PRNGKey(0))
    for _ in range(3):
        state = env.step(state, jnp.zeros(6))
    assert float(state.done) == 1.0
    assert float(state.info["truncated"]) == 1.0 and float(state.info["terminated"]) == 0.0
    assert float(state.info["step"]) == 0.0  # auto-reset
    assert float(state.metrics["episode_length"]) == 3.0


def test_leaving_workspace_costs_like_a_collision(kin_env):
    state = kin_env.reset(jax.random.PRNGKey(0))
    step = jax.jit(kin_env.step)
    for _ in range(60):
        state = step(state, -jnp.ones(6))
        if float(state.done):
            break
    assert float(state.info["terminated"]) == 1.0
    assert float(state.metrics["out_of_workspace"]) == 1.0
    assert float(state.metrics["reward/R_workspace"]) == -100.0
    # next_obs is the state the episode ended in, obs is already the fresh start.
    assert not np.allclose(state.info["next_obs"], state.obs)
    np.testing.assert_allclose(state.obs[3:6], [0.0, 1.3, 1.19], atol=1e-5)


def test_mjx_step_matches_c_mujoco_in_contact(mjx_env):
    """One env step (20 substeps) from a state with the shaft pressed against a wall."""
    model = mjx_env.mj_model
    q_in = _aligned_qpos(mjx_env, 0.02)
    data = mujoco.MjData(model)
    data.qpos[:] = q_in
    data.qpos[0] += 0.0003  # 0.35 mm sideways, and the servo pushes on into the wall
    data.ctrl[:] = data.qpos
    data.ctrl[0] += 0.0003
    mujoco.mj_forward(model, data)
    mx = mjx.put_model(model, impl="jax")
    dx = mjx.put_data(model, data)
    step = jax.jit(mjx.step)
    for _ in range(mjx_env.config.substeps):
        mujoco.mj_step(model, data)
        dx = step(mx, dx)
    assert data.ncon > 0 and int(np.sum(np.asarray(dx._impl.contact.dist) < 0)) > 0
    # float32 and MJX's own box-box contact points: joint angles agree to 5e-5 rad, the tip to 20 µm.
    np.testing.assert_allclose(np.asarray(dx.qpos), data.qpos, atol=5e-5)
    tip = model.site("shaft_tip").id
    assert np.linalg.norm(np.asarray(mjx.forward(mx, dx).site_xpos[tip]) - data.site_xpos[tip]) < 2e-5
    np.testing.assert_allclose(np.asarray(dx.qvel), data.qvel, atol=5e-3)
    force_c, force_x = data.sensordata[:3], np.asarray(dx.sensordata[:3])
    assert np.linalg.norm(force_c) > 5.0  # really in contact
    np.testing.assert_allclose(force_x, force_c, rtol=0.1, atol=0.5)


def test_free_motion_at_full_speed_is_no_collision(mjx_env, mjx_step):
    """Full joint speed (3° per step on all joints) with gravity, including a reversal."""
    reset = jax.jit(jax.vmap(mjx_env.reset))
    state = reset(jax.random.split(jax.random.PRNGKey(0), 2))
    actions = [jnp.ones((2, 6))] * 4 + [-jnp.ones((2, 6))] * 4
    for action in actions:
        state = mjx_step(state, action)
        assert float(state.metrics["collision"].max()) == 0.0
        assert float(state.metrics["force_rate"].max()) < 1.0
        assert float(state.metrics["torque_rate"].max()) < 0.01
    # The raw sensor does move with the arm: it reads the shaft's weight and inertia.
    assert np.abs(np.asarray(state.data.sensordata)).max() > 1.0


def test_physics_blow_up_ends_only_that_episode(mjx_env, mjx_step):
    reset = jax.jit(jax.vmap(mjx_env.reset))
    state = reset(jax.random.split(jax.random.PRNGKey(1), 2))
    poisoned = state.data.replace(qvel=state.data.qvel.at[0, 2].set(jnp.nan))
    state = state.replace(data=poisoned)
    state = mjx_step(state, jnp.zeros((2, 6)))
    assert state.metrics["nan"].tolist() == [1.0, 0.0]
    assert state.done.tolist() == [1.0, 0.0]
    assert float(state.reward[0]) == -100.0
    for leaf in jax.tree.leaves((state.obs, state.reward, state.data.qpos, state.data.qvel,
                                 state.metrics, state.info["next_obs"])):
        assert np.all(np.isfinite(np.asarray(leaf)))
