"""The env: MJX against C MuJoCo, State shapes, bad input, blow-ups, episode ends, collision test."""

import math

from jax import lax
import jax
import jax.numpy as jnp
from mujoco import mjx
import mujoco
import numpy as np
import pytest

from mjx_assembly import ConfigError, EnvConfig, make_env
from mjx_assembly.env import kinematics
from mjx_assembly.env.expert import make_expert


@pytest.fixture(scope="module")
def kin_env():
    return make_env(task="square", backend="kinematic", max_episode_steps=200)


@pytest.fixture(scope="module")
def mjx_env():
    return make_env(task="square")


@pytest.fixture(scope="module")
def mjx_step(mjx_env):
    return jax.jit(jax.vmap(mjx_env.step), compiler_options=mjx_env.compiler_options)


def _aligned_qpos(env, depth):
    """Joint angles with the tip ``depth`` m inside the bore, from a kinematic expert rollout."""
    kin = make_env(env.config, backend="kinematic", success_depth=depth, max_episode_steps=200)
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
        make_env(task="hexagon")
    with pytest.raises(ConfigError, match="lambda_z"):
        make_env(task="square", lambda_z=1.5)
    with pytest.raises(ConfigError, match="physics_dt"):
        make_env(task="square", physics_dt=0.003)
    with pytest.raises(TypeError, match="no_such_field"):
        make_env(task="square", no_such_field=1)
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
    env = make_env(task="round", backend="kinematic", obs_joint_angles=True, obs_relative_pose=True)
    assert env.obs_size == 15 + 6 + 12
    o1, o2 = env.agent_obs_indices
    joints = env.obs_layout["joint_angles"]
    assert set(joints) <= set(o1) and set(joints) <= set(o2)
    state = env.reset(jax.random.PRNGKey(0))
    np.testing.assert_allclose(state.obs[env.obs_layout["tip_in_hole"]], [0.0, 0.1, 0.34], atol=1e-5)
    np.testing.assert_allclose(state.obs[env.obs_layout["tip_in_hole_fine"]],
                               np.tanh(np.array([0.0, 0.1, 0.34]) / 0.005), atol=1e-5)
    assert set(env.obs_layout["rotation_error"]) <= set(o2)
    assert not set(env.obs_layout["rotation_error"]) & set(o1)


def test_shared_relative_pose_reaches_both_agents_and_changes_nothing_else():
    split = make_env(backend="kinematic", obs_relative_pose=True)
    shared = make_env(backend="kinematic", obs_relative_pose=True, obs_shared_relative_pose=True)
    relative = np.concatenate([shared.obs_layout[k] for k in
                               ("tip_in_hole", "tip_in_hole_fine", "rotation_error", "rotation_error_fine")])
    for own, wide in zip(split.agent_obs_indices, shared.agent_obs_indices):
        assert set(relative) <= set(wide)
        assert set(wide) == set(own) | set(relative)
    key = jax.random.PRNGKey(3)
    np.testing.assert_array_equal(split.reset(key).obs, shared.reset(key).obs)
    with pytest.raises(ConfigError, match="needs obs_relative_pose"):
        EnvConfig(obs_shared_relative_pose=True)


def test_nan_action_is_clipped_and_counted(kin_env):
    state = kin_env.reset(jax.random.PRNGKey(0))
    out = kin_env.step(state, jnp.array([jnp.nan, 5.0, -5.0, 0.0, 0.0, jnp.inf]))
    assert float(out.metrics["nan_action"]) == 1.0
    step = np.asarray(out.info["target"] - state.info["target"])
    np.testing.assert_allclose(step, [0, math.radians(3), -math.radians(3), 0, 0, 0], atol=1e-6)
    assert np.all(np.isfinite(np.asarray(out.obs)))


def test_truncation_is_not_termination():
    env = make_env(task="square", backend="kinematic", max_episode_steps=3)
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
    step = jax.jit(mjx.step, compiler_options=mjx_env.compiler_options)
    for _ in range(mjx_env.config.substeps):
        mujoco.mj_step(model, data)
        dx = step(mx, dx)
    assert data.ncon > 0 and int(np.sum(np.asarray(dx._impl.contact.dist) < 0)) > 0
    # float32 and MJX's own box-box contact points: joint angles agree to 5e-5 rad, the tip to 20 µm.
    np.testing.assert_allclose(np.asarray(dx.qpos), data.qpos, atol=5e-5)
    tip = model.site("shaft_tip").id
    # Jitted: MJX op by op takes ~45 s on a CPU for this one call.
    kinematics_x = jax.jit(mjx.kinematics, compiler_options=mjx_env.compiler_options)
    assert np.linalg.norm(np.asarray(kinematics_x(mx, dx).site_xpos[tip]) - data.site_xpos[tip]) < 2e-5
    np.testing.assert_allclose(np.asarray(dx.qvel), data.qvel, atol=5e-3)
    force_c, force_x = data.sensordata[:3], np.asarray(dx.sensordata[:3])
    assert np.linalg.norm(force_c) > 5.0  # really in contact
    np.testing.assert_allclose(force_x, force_c, rtol=0.1, atol=0.5)


def test_mjx_programs_on_a_cpu_ask_for_the_older_fusion_emitters(mjx_env, kin_env):
    """On a CPU the MJX env's programs compile with the older XLA fusion emitters (several times
    faster there: benchmarks/cpu_emitters.py); the toy's keep XLA's defaults. The contact test
    below compares MJX compiled this way with C MuJoCo."""
    assert jax.default_backend() == "cpu"
    assert mjx_env.compiler_options == {"xla_cpu_use_fusion_emitters": False}
    assert kin_env.compiler_options is None


def test_free_motion_at_full_speed_is_no_collision(mjx_env, mjx_step):
    """Full joint speed (3° per step on all joints) with gravity, including a reversal."""
    reset = jax.jit(jax.vmap(mjx_env.reset), compiler_options=mjx_env.compiler_options)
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
    reset = jax.jit(jax.vmap(mjx_env.reset), compiler_options=mjx_env.compiler_options)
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


def test_cartesian_actions_move_the_tip_along_the_hole_axes():
    """action_space='cartesian': an action is a tip twist in the hole frame, checked against the FK."""
    # Start over the hole, away from the paper's start pose: θ5 = 0 there is a wrist singularity,
    # where joint 1's turn of the tool cannot be undone and a pure translation is infeasible.
    aligned = tuple(math.radians(a) for a in (0.0, 16.9, -13.9, 0.0, 87.0, 0.0))
    env = make_env(task="square", backend="kinematic", action_space="cartesian", start_qpos=aligned,
                   hole_tilt=math.radians(10), kinematic_walls=False)
    state = env.reset(jax.random.PRNGKey(0))
    hole_rot = state.info["hole_rot"]
    tip0, rot0 = kinematics.tip_pose(state.info["target"])
    # 0.3 of the limit along the hole's own x axis: small enough to stay inside the 3° joint limit.
    action = jnp.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0])
    nxt = env.step(state, action)
    tip1, rot1 = kinematics.tip_pose(nxt.info["target"])
    moved_hole = np.asarray(hole_rot.T @ (tip1 - tip0))
    expected = 0.3 * env.config.max_translation_step
    np.testing.assert_allclose(moved_hole, [expected, 0.0, 0.0], atol=0.03 * expected)
    turn = np.asarray(kinematics.rotation_error_vector(rot0, rot1))
    assert np.linalg.norm(turn) < math.radians(0.05)
    # A rotation action about the hole z axis turns the tip about it and barely moves the tip.
    nxt = env.step(state, jnp.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.5]))
    tip2, rot2 = kinematics.tip_pose(nxt.info["target"])
    turn_hole = np.asarray(hole_rot.T @ kinematics.rotation_error_vector(rot0, rot2))
    np.testing.assert_allclose(turn_hole, [0, 0, 0.5 * env.config.max_rotation_step], atol=2e-4)
    assert np.linalg.norm(np.asarray(tip2 - tip0)) < 2e-4
    # Never more than the per-joint limit, whatever the action.
    nxt = env.step(state, jnp.ones(6))
    assert np.max(np.abs(np.asarray(nxt.info["target"] - state.info["target"]))) <= env.config.max_joint_step + 1e-6
    # action_of_twist inverts joint_step_of (inside the limits).
    twist = jnp.concatenate([hole_rot @ jnp.array([0.002, -0.001, 0.003]), hole_rot @ jnp.array([0.0, 0.01, 0.0])])
    hole_pos = state.info["hole_pos"]
    a = env.action_of_twist(twist, state.info["target"], hole_pos, hole_rot)
    dq = env.joint_step_of(a, state.info["target"], hole_pos, hole_rot)
    np.testing.assert_allclose(np.asarray(kinematics.tip_jacobian(state.info["target"]) @ dq),
                               np.asarray(twist), atol=1e-5)
    with pytest.raises(ConfigError, match="action_space"):
        make_env(task="square", action_space="polar")
    with pytest.raises(ConfigError, match="max_translation_step"):
        make_env(task="square", action_space="cartesian", max_translation_step=0.2)


@pytest.mark.parametrize("refinement", [0, 1])
def test_cartesian_action_of_twist_makes_the_step_of_the_asked_damping(refinement):
    """The reward-only presets solve a Cartesian action with damping 0.01 (``cartesian_damping``),
    which shortens the expert's twist along the arm's weak directions (its descent then drifted
    into the wall: 8/8 collisions on the toy in ``gpu_rl``'s env); refinement passes shorten it
    less but still (the search's open-loop descent in the bore met the wall 0.4 mm off under one
    pass). ``action_of_twist(..., damping=d)`` picks the action whose joint step under the env's
    solve is the damped least-squares step at d, against numpy's solve in float64."""
    env = make_env(task="square", backend="kinematic", action_space="cartesian", cartesian_damping=0.01,
                   cartesian_refinement=refinement)
    state = env.reset(jax.random.PRNGKey(0))
    q, hole_pos, hole_rot = state.info["target"], state.info["hole_pos"], state.info["hole_rot"]
    twist = jnp.concatenate([hole_rot @ jnp.array([0.0001, -0.00005, -0.0002]),
                             hole_rot @ jnp.array([0.0002, 0.0004, 0.0])])
    jac = np.asarray(kinematics.tip_jacobian(q), np.float64)
    t = np.asarray(twist, np.float64)
    dls = lambda d: np.linalg.solve(jac.T @ jac + d * np.eye(6), jac.T @ t)
    step = lambda a: np.asarray(env.joint_step_of(a, q, hole_pos, hole_rot), np.float64)
    asked = step(env.action_of_twist(twist, q, hole_pos, hole_rot, damping=1e-4))
    np.testing.assert_allclose(asked, dls(1e-4), rtol=1e-3, atol=1e-7)
    own = step(env.action_of_twist(twist, q, hole_pos, hole_rot))  # default: the env's own solve
    if refinement == 0:
        np.testing.assert_allclose(own, dls(0.01), rtol=1e-3, atol=1e-7)
    # The two differ by more than the tolerance above: by over 5% without refinement, by 0.6% of
    # the step here with one pass.
    differ = 0.05 if refinement == 0 else 0.003
    assert np.linalg.norm(own - asked) > differ * np.linalg.norm(asked), refinement


def test_fine_lateral_step_near_the_hole_only():
    """fine_lateral_step: sideways action units are fine on the axis just above the entrance, ramp
    back to coarse beyond twice the radius, and the axial and rotational units never change."""
    aligned = jnp.asarray([math.radians(a) for a in (0.0, 16.9, -13.9, 0.0, 87.0, 0.0)])
    env = make_env(task="square", backend="kinematic", action_space="cartesian", fine_lateral_step=0.001)
    tip, _ = kinematics.tip_pose(aligned)
    hole_rot = jnp.eye(3)
    coarse, fine = env.config.max_translation_step, 0.001

    def units(offset):  # the hole placed so that the tip sits at ``offset`` in its frame
        return np.asarray(env.twist_per_action(aligned, tip - jnp.asarray(offset), hole_rot))

    np.testing.assert_allclose(units([0.0, 0.0, 0.005])[:3], [fine, fine, coarse], rtol=1e-5)
    np.testing.assert_allclose(units([0.0, 0.0, -0.05])[:2], fine, rtol=1e-5)  # in the bore
    np.testing.assert_allclose(units([0.003, 0.0, 0.005])[:2], fine + 0.5 * (coarse - fine), rtol=1e-4)
    np.testing.assert_allclose(units([0.0, 0.0, 0.05])[:3], coarse, rtol=1e-5)
    np.testing.assert_allclose(units([0.0, 0.0, 0.005])[3:], env.config.max_rotation_step, rtol=1e-6)
    # The joint step realises the fine unit: 0.3 sideways is 0.3 mm.
    hole_pos = tip - jnp.asarray([0.0, 0.0, 0.005])
    dq = env.joint_step_of(jnp.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.0]), aligned, hole_pos, hole_rot)
    np.testing.assert_allclose(np.asarray(kinematics.tip_jacobian(aligned) @ dq)[:3], [3e-4, 0, 0],
                               atol=3e-6)
    with pytest.raises(ConfigError, match="fine_lateral_step"):
        make_env(task="square", action_space="cartesian", fine_lateral_step=0.02)


def _dot_precisions(jaxpr) -> list:
    """Precision of every dot_general in a jaxpr, sub-jaxprs (scan, cond, pjit, custom rules) included."""
    found = []
    for eqn in jaxpr.eqns:
        if eqn.primitive.name == "dot_general":
            found.append(eqn.params.get("precision"))
        for value in eqn.params.values():
            for sub in (value if isinstance(value, (tuple, list)) else (value,)):
                inner = getattr(sub, "jaxpr", sub)
                if hasattr(inner, "eqns"):
                    found += _dot_precisions(inner)
    return found


@pytest.mark.parametrize("backend", ["kinematic", "mjx"])
def test_env_and_expert_trace_full_float32_matmuls(backend):
    """GPUs default float32 matmuls to TF32, which broke the round-hole expert on an H100 (0/256);
    every product the physics, kinematics and expert trace must ask for full float32."""
    env = make_env(task="round", backend=backend, action_space="cartesian")
    state = env.reset(jax.random.PRNGKey(0))
    expert = make_expert(env)
    for fn, args in ((env.step, (state, jnp.zeros(6))), (env.reset, (jax.random.PRNGKey(1),)),
                     (expert, (state,))):
        precisions = _dot_precisions(jax.make_jaxpr(fn)(*args).jaxpr)
        assert precisions, fn
        highest = (lax.Precision.HIGHEST, lax.Precision.HIGHEST)
        assert all(p == highest for p in precisions), (fn, set(map(str, precisions)))
