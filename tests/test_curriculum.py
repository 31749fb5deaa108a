"""The reward-only machinery: inverse kinematics, the start-state curriculum, the presets without
an expert, and evaluation from the paper's start pose whatever the training starts were."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_assembly import make_env
from mjx_assembly.agents.networks import Actor, actor_logits
from mjx_assembly.configs import ConfigError
from mjx_assembly.env import kinematics, rewards
from mjx_assembly.env.config import EnvConfig
from mjx_assembly.eval.config import eval_env_config
from mjx_assembly.train.config import preset
from mjx_assembly.train.trainer import make_train, next_difficulty
from repo_scripts import load_script
from test_kinematics import _mdh_chain
from test_uncertainty import ALIGNED_20MM

# The toy with the curriculum and a drawn hole pose (the gpu_rl ranges), few envs.
CURRICULUM_ENV = dict(backend="kinematic", action_space="cartesian", obs_relative_pose=True,
                      start_curriculum=True, hole_pos_range=(0.1, 0.1), hole_tilt=0.34906585,
                      hole_tilt_range=0.47996554)


@pytest.fixture(scope="module")
def env():
    return make_env(task="square", **CURRICULUM_ENV)


@pytest.fixture(scope="module")
def reset_at(env):
    """reset(key, difficulty, paper_prob) over a batch of keys, compiled once."""
    def one(key, difficulty, paper_prob):
        return env.reset_with_hole(*env.reset_inputs(key), difficulty=difficulty, paper_prob=paper_prob)
    return jax.jit(jax.vmap(one, in_axes=(0, None, None)))


def test_inverse_kinematics_reaches_the_pose_by_the_mdh_product():
    rng = np.random.default_rng(0)
    solve = jax.jit(lambda p, r, q: kinematics.inverse_kinematics(p, r, q, iterations=60))
    for _ in range(4):
        q_true = rng.uniform(-0.6, 0.6, 6) + np.array([0, 0.3, -0.3, 0, 1.5, 1.5])
        pos, rot = kinematics.tip_pose(jnp.asarray(q_true, jnp.float32))  # the target pose
        q, res_pos, res_rot = solve(pos, rot, jnp.asarray(q_true + rng.uniform(-0.3, 0.3, 6), jnp.float32))
        assert float(res_pos) < 1e-5 and float(res_rot) < 1e-4
        # The solution checked by the independent float64 MDH chain, not by the FK it inverted.
        got = _mdh_chain(np.asarray(q, np.float64))[-1]
        ref = _mdh_chain(q_true)[-1]
        np.testing.assert_allclose(got[:3, :3], ref[:3, :3], atol=1e-4)
        np.testing.assert_allclose(got[:3, 3], ref[:3, 3], atol=1e-5)


def test_ik_is_damped_at_the_singular_paper_start():
    # θ = 0 is a wrist singularity; the solver must still move off it to an aligned pose.
    hole = jnp.array([0.0, 1.2, 0.88])
    q, res_pos, res_rot = kinematics.inverse_kinematics(hole, jnp.eye(3), jnp.zeros(6), iterations=60)
    assert np.all(np.isfinite(np.asarray(q)))
    assert float(res_pos) < 1e-5 and float(res_rot) < 1e-4


def _tip_in_hole(env, state):
    return np.asarray(state.obs[:, env.obs_layout["tip_in_hole"]])


def test_easiest_level_starts_aligned_in_the_bore(env, reset_at):
    c = env.config
    s = reset_at(jax.random.split(jax.random.PRNGKey(0), 64), jnp.float32(0.0), jnp.float32(0.0))
    assert not np.asarray(s.info["paper_start"]).any()
    tip = _tip_in_hole(env, s)
    np.testing.assert_allclose(tip[:, 2], -(c.success_depth - c.curriculum_bore_margin), atol=1e-4)
    np.testing.assert_allclose(tip[:, :2], 0.0, atol=1e-4)
    # Aligned with the drawn hole (every hole pose differs), and clear of the walls: a zero action
    # neither collides nor succeeds.
    step = jax.jit(jax.vmap(env.step))(s, jnp.zeros((64, 6)))
    assert float(jnp.max(step.metrics["orientation_error"])) < math.radians(0.1)  # float32 arccos near 1
    assert not np.asarray(step.metrics["collision"]).any()
    assert not np.asarray(step.metrics["success"]).any()


def test_difficulty_widens_the_starts_up_to_the_paper_pose(env, reset_at):
    keys = jax.random.split(jax.random.PRNGKey(1), 256)
    heights = {}
    for d in (0.25, 0.5, 1.0):
        s = reset_at(keys, jnp.float32(d), jnp.float32(0.0))
        heights[d] = _tip_in_hole(env, s)[:, 2]
    c = env.config
    bottom = -(c.success_depth - c.curriculum_bore_margin)
    # u ~ U(0, d): d = 0.5 reaches curriculum_top_height on the axis, d = 1 blends up to the start.
    assert heights[0.25].max() <= bottom + 0.5 * (c.curriculum_top_height - bottom) + 1e-4
    assert heights[0.5].max() <= c.curriculum_top_height + 1e-4
    paper = reset_at(keys[:4], jnp.float32(0.0), jnp.float32(1.0))
    paper_height = _tip_in_hole(env, paper)[:, 2]
    assert heights[1.0].max() > 0.5 * paper_height.min()
    np.testing.assert_allclose(np.asarray(paper.info["paper_start"]), 1.0)
    np.testing.assert_allclose(np.asarray(paper.data.qpos), 0.0, atol=1e-6)


def test_auto_reset_keeps_the_difficulty(env, reset_at):
    s = reset_at(jax.random.split(jax.random.PRNGKey(2), 8), jnp.float32(0.0), jnp.float32(0.0))
    # The trainer writes the difficulty into the state between chunks.
    s = s.replace(info={**s.info, "difficulty": jnp.full(8, 0.3, jnp.float32)})
    push = jnp.zeros((8, 6)).at[:, 2].set(-1.0)   # one full step down from the deepest start
    s = jax.jit(jax.vmap(env.step))(s, push)
    assert np.asarray(s.metrics["success"]).all()
    np.testing.assert_allclose(np.asarray(s.info["difficulty"]), 0.3)


def test_evaluation_starts_at_the_paper_pose():
    cfg = preset("gpu_rl").env
    assert cfg.start_curriculum
    for experiment in (1, 2, 3, 4):
        assert not eval_env_config(cfg, experiment).start_curriculum


@pytest.mark.parametrize("name", ["cpu_rl", "gpu_rl"])
def test_reward_only_presets_have_no_expert(name):
    config = preset(name)
    assert config.expert_fraction == 0 and config.agent.bc_weight == 0 and not config.uses_expert
    d = config.to_dict()
    assert d["expert_fraction"] == 0 and d["agent"]["bc_weight"] == 0
    assert d["env"]["start_curriculum"] is True


def test_curriculum_config_errors():
    with pytest.raises(ConfigError, match="curriculum_axis_share"):
        EnvConfig(curriculum_axis_share=1.0)
    with pytest.raises(ConfigError, match="curriculum_paper_prob"):
        EnvConfig(curriculum_paper_prob=1.5)
    with pytest.raises(ConfigError, match="curriculum_demote"):
        preset("cpu_rl", curriculum_demote=0.9, curriculum_promote=0.5)


def test_trainer_moves_the_difficulty_and_stores_no_expert_label():
    """One tiny chunk: the replay has no expert field, greedy envs start at the paper pose, and the
    difficulty follows the chunk's curriculum success rate by the promote / demote rule."""
    base = preset("cpu_rl")
    # With the pose error grown by the curriculum, which adds one metric and changes nothing else.
    config = preset("cpu_rl", num_envs=8, hidden_width=16, batch_size=16, updates_per_step=1,
                    steps_per_chunk=4, warmup_steps=8, replay_capacity=200, greedy_fraction=0.25,
                    curriculum_min_episodes=1, curriculum_promote=0.0, curriculum_demote=0.0,
                    env=base.env.replace(hole_lateral_error=0.001, curriculum_pose_error=0.5))
    env = make_env(config.env)
    init, run_chunk = make_train(config, env)
    state = jax.jit(init)(jax.random.PRNGKey(0))
    assert state.replay.data.expert_action is None
    np.testing.assert_allclose(np.asarray(state.env_state.info["paper_prob"])[-2:], 1.0)
    state, metrics = jax.jit(run_chunk)(state)
    # promote at 0: any chunk with a finished curriculum episode raises the difficulty one step.
    finished = float(metrics["curriculum_episodes_this_chunk"])
    expected = config.curriculum_step if finished >= 1 else 0.0
    np.testing.assert_allclose(float(metrics["curriculum_difficulty"]), expected, atol=1e-6)
    np.testing.assert_allclose(np.asarray(state.env_state.info["difficulty"]), expected, atol=1e-6)
    np.testing.assert_allclose(float(metrics["curriculum_pose_error_scale"]), expected / 0.5, atol=1e-6)


def test_pose_error_curriculum_grows_the_error_of_curriculum_starts_only():
    """``curriculum_pose_error``: a curriculum start draws d / value of each error magnitude, a paper
    start and a noise-free env (paper_prob 1) the whole; the magnitudes kept for the next episode
    stay whole; curriculum starts are placed on the physical hole's axis."""
    env_e = make_env(task="square", **CURRICULUM_ENV, hole_lateral_error=0.002,
                     hole_tilt_error=math.radians(1.0), curriculum_pose_error=0.5)
    one = jax.jit(jax.vmap(lambda key, d, p: env_e.reset_with_hole(
        *env_e.reset_inputs(key), difficulty=d, paper_prob=p), in_axes=(0, None, None)))
    keys = jax.random.split(jax.random.PRNGKey(5), 256)
    for d, p, curriculum_share in ((0.0, 0.3, 0.0), (0.25, 0.3, 0.5), (0.4, 0.3, 0.8), (0.7, 0.3, 1.0),
                                   (0.25, 1.0, 1.0)):
        info = jax.device_get(one(keys, jnp.float32(d), jnp.float32(p)).info)
        lateral = np.linalg.norm(info["hole_error"][:, :2], axis=1)
        tilt = np.linalg.norm(info["hole_error"][:, 3:5], axis=1)
        paper = info["paper_start"] > 0
        share = np.where(paper, 1.0, curriculum_share)   # 'fixed': exactly that share of each size
        np.testing.assert_allclose(lateral, 0.002 * share, atol=1e-7)
        np.testing.assert_allclose(tilt, math.radians(1.0) * share, atol=1e-7)
        np.testing.assert_allclose(info["pose_error"][:, 0], 0.002)
        if p < 1:
            assert 0.15 < paper.mean() < 0.45 and (~paper).any()
    # Starts of level 0.25 or less lie in the bore, on the physical axis.
    s = one(keys, jnp.float32(0.25), jnp.float32(0.0))
    tip, _ = jax.vmap(kinematics.tip_pose)(s.data.qpos)
    local = np.einsum("nji,nj->ni", np.asarray(s.info["hole_rot"]), np.asarray(tip - s.info["hole_pos"]))
    on_axis = np.asarray(s.info["start_level"]) <= 0.25
    assert on_axis.sum() > 100
    np.testing.assert_allclose(local[on_axis, :2], 0.0, atol=2e-4)
    # With the error grown last (from difficulty 1 to 2): none until the starts reach the paper's
    # pose, then half at 1.5; the trainer's difficulty goes up to 2.
    env_l = make_env(env_e.config.replace(curriculum_pose_error=2.0, curriculum_pose_error_from=1.0))
    last = jax.jit(jax.vmap(lambda key, d: env_l.reset_with_hole(
        *env_l.reset_inputs(key), difficulty=d, paper_prob=jnp.float32(0.3)), in_axes=(0, None)))
    for d, curriculum_share in ((0.7, 0.0), (1.5, 0.5), (2.0, 1.0)):
        info = jax.device_get(last(keys, jnp.float32(d)).info)
        paper = info["paper_start"] > 0
        np.testing.assert_allclose(np.linalg.norm(info["hole_error"][:, :2], axis=1),
                                   0.002 * np.where(paper, 1.0, curriculum_share), atol=1e-7)
    assert env_l.config.curriculum_top_difficulty == 2.0 and env_e.config.curriculum_top_difficulty == 1.0
    train_l = preset("cpu_rl", env=preset("cpu_rl").env.replace(
        hole_lateral_error=0.002, curriculum_pose_error=2.0, curriculum_pose_error_from=1.0))
    up = lambda d: float(next_difficulty(jnp.float32(d), jnp.float32(100), jnp.float32(100), train_l))
    assert up(1.0) == pytest.approx(1.0 + train_l.curriculum_step) and up(2.0) == 2.0
    # Evaluation starts at the paper's pose with the full error.
    for experiment in (1, 2):
        evaluated = eval_env_config(env_e.config, experiment, paper_conditions=False)
        assert not evaluated.start_curriculum and evaluated.curriculum_pose_error == 0
        assert evaluated.hole_lateral_error == 0.002
    with pytest.raises(ConfigError, match="curriculum_pose_error"):
        EnvConfig(start_curriculum=True, curriculum_pose_error=0.5)   # no error to grow
    with pytest.raises(ConfigError, match="curriculum_pose_error"):
        EnvConfig(hole_lateral_error=0.001, curriculum_pose_error=0.5)   # no curriculum
    with pytest.raises(ConfigError, match="curriculum_pose_error"):
        EnvConfig(start_curriculum=True, hole_lateral_error=0.001, curriculum_pose_error=2.5)
    with pytest.raises(ConfigError, match="curriculum_pose_error_from"):
        EnvConfig(start_curriculum=True, hole_lateral_error=0.001, curriculum_pose_error=1.0,
                  curriculum_pose_error_from=1.0)


def test_make_env_builds_the_env_its_config_names():
    config = EnvConfig(task="round", backend="kinematic")
    env = make_env(config)
    assert env.config == config and env.config.hole_width == pytest.approx(0.0408)
    assert make_env(task="round", backend="kinematic") is env  # one env per config
    assert make_env(config, max_episode_steps=7).config == config.replace(max_episode_steps=7)
    with pytest.raises(TypeError, match="EnvConfig"):
        make_env("round")


def test_fine_rotation_step_near_the_hole_only(env, reset_at):
    fine = make_env(task="square", backend="kinematic", action_space="cartesian",
                    fine_lateral_step=0.0002, fine_rotation_step=math.radians(0.1))
    s = reset_at(jax.random.split(jax.random.PRNGKey(3), 2), jnp.float32(0.0), jnp.float32(0.0))
    hole_pos, hole_rot = s.info["hole_pos"][0], s.info["hole_rot"][0]
    in_bore = fine.twist_per_action(s.info["target"][0], hole_pos, hole_rot)
    far = fine.twist_per_action(jnp.zeros(6), hole_pos, hole_rot)      # the paper's start pose
    np.testing.assert_allclose(in_bore, [0.0002, 0.0002, 0.01] + [math.radians(0.1)] * 3, rtol=1e-5)
    np.testing.assert_allclose(far, [0.01, 0.01, 0.01] + [math.radians(2.0)] * 3, rtol=1e-5)
    with pytest.raises(ConfigError, match="fine_rotation_step"):
        EnvConfig(fine_rotation_step=math.radians(5.0))


def test_actor_logits_are_the_actor_before_its_tanh():
    actor = Actor(action_size=3, hidden_width=16)
    params = actor.init(jax.random.PRNGKey(0), jnp.zeros(7))
    obs = 3.0 * jax.random.normal(jax.random.PRNGKey(1), (5, 7))
    np.testing.assert_allclose(np.tanh(actor_logits(params, obs)), actor.apply(params, obs), atol=1e-6)


def test_frontier_share_draws_that_share_at_the_current_level():
    """With ``curriculum_frontier_share`` that share of the starts lies in [d − width, d], the rest
    over [0, d]; the start levels it logs are the ones it drew."""
    env_f = make_env(task="square", **CURRICULUM_ENV, curriculum_frontier_share=0.5,
                     curriculum_frontier_width=0.1)
    one = lambda key: env_f.reset_with_hole(*env_f.reset_inputs(key), difficulty=jnp.float32(0.6),
                                             paper_prob=jnp.float32(0.0))
    s = jax.jit(jax.vmap(one))(jax.random.split(jax.random.PRNGKey(4), 512))
    level = np.asarray(s.info["start_level"])[~np.asarray(s.info["paper_start"], bool)]
    assert level.max() <= 0.6 + 1e-6
    at_frontier = np.mean(level >= 0.5)
    assert at_frontier == pytest.approx(0.5 + 0.5 / 6, abs=0.07)   # the frontier draws + U(0, d)'s own
    with pytest.raises(ConfigError, match="curriculum_frontier_share"):
        EnvConfig(curriculum_frontier_share=1.5)


def test_top_angle_turns_the_starts_above_the_entrance_only():
    top = math.radians(10.0)
    env_t = make_env(task="square", **CURRICULUM_ENV, curriculum_top_angle=top)
    one = lambda key: env_t.reset_with_hole(*env_t.reset_inputs(key), difficulty=jnp.float32(0.5),
                                             paper_prob=jnp.float32(0.0))
    s = jax.jit(jax.vmap(one))(jax.random.split(jax.random.PRNGKey(3), 128))
    assert not np.asarray(s.info["paper_start"]).any()   # IK reached every turned pose
    geo = jax.vmap(lambda q, hp, hr: rewards.geometry(*kinematics.tip_pose(q), hp, hr, env_t.config))(
        s.data.qpos, s.info["hole_pos"], s.info["hole_rot"])
    height, angle = np.asarray(geo.vertical), np.asarray(geo.orientation_error)
    c = env_t.config
    bound = top * np.clip(height / c.curriculum_top_height, 0.0, 1.0) + math.radians(0.1)
    assert np.all(angle <= bound)
    assert np.all(angle[height < 0] < math.radians(0.1))          # aligned in the bore
    assert np.max(angle[height > 0.5 * c.curriculum_top_height]) > 0.5 * top
    with pytest.raises(ConfigError, match="curriculum_top_angle"):
        EnvConfig(curriculum_top_angle=-0.1)


def test_rotation_unit_follows_the_orientation_error():
    """With ``rotation_step_per_error`` the rotation unit is k times the tip's orientation error
    from the hole axis, within [fine, max]: coarse for a shaft turned far off, fine once aligned,
    wherever the tip is."""
    fine_unit, k = math.radians(0.1), 0.5
    by_error = make_env(task="square", backend="kinematic", action_space="cartesian",
                        fine_rotation_step=fine_unit, rotation_step_per_error=k)
    hole_pos, hole_rot = jnp.asarray(by_error.config.hole_pos), jnp.eye(3)
    aligned = jnp.array(ALIGNED_20MM)  # 20 mm above the hole, aligned
    for degrees in (0.0, 1.0, 3.0, 10.0):
        turn = kinematics.quaternion_to_rotation(kinematics.axis_angle_quaternion([1.0, 0.0, 0.0],
                                                                                  math.radians(degrees)))
        q = kinematics.inverse_kinematics(hole_pos + jnp.array([0.0, 0.0, 0.02]), hole_rot @ turn,
                                          aligned, iterations=60)[0]
        error = float(rewards.geometry(*kinematics.tip_pose(q), hole_pos, hole_rot,
                                       by_error.config).orientation_error)
        assert error == pytest.approx(math.radians(degrees), abs=1e-4)
        unit = np.asarray(by_error.twist_per_action(q, hole_pos, hole_rot))
        expected = min(max(k * error, fine_unit), math.radians(2.0))
        np.testing.assert_allclose(unit[3:], [expected] * 3, rtol=1e-3, atol=1e-6)
        np.testing.assert_allclose(unit[:3], [0.01] * 3, rtol=1e-6)   # translation untouched
    with pytest.raises(ConfigError, match="rotation_step_per_error"):
        EnvConfig(rotation_step_per_error=0.5)                  # no fine unit: an aligned shaft could not turn


def test_lateral_unit_follows_the_distance_from_the_axis():
    """With ``lateral_step_per_error`` the sideways unit is k times the tip's distance from the hole
    axis, within [fine, max], at any height; the axial and rotation units stay as they were."""
    fine_unit, k = 0.0002, 0.5
    by_error = make_env(task="square", backend="kinematic", action_space="cartesian",
                        fine_lateral_step=fine_unit, lateral_step_per_error=k)
    hole_pos, hole_rot = jnp.asarray(by_error.config.hole_pos), jnp.eye(3)
    aligned = jnp.array(ALIGNED_20MM)  # 20 mm above the hole, aligned
    for offset, height in ((0.0, 0.02), (0.001, 0.02), (0.006, -0.03), (0.05, 0.1)):
        q = kinematics.inverse_kinematics(hole_pos + jnp.array([0.0, offset, height]), hole_rot,
                                          aligned, iterations=60)[0]
        lateral = float(rewards.geometry(*kinematics.tip_pose(q), hole_pos, hole_rot,
                                         by_error.config).lateral)
        assert lateral == pytest.approx(offset, abs=1e-6)
        unit = np.asarray(by_error.twist_per_action(q, hole_pos, hole_rot))
        expected = min(max(k * lateral, fine_unit), 0.01)
        np.testing.assert_allclose(unit[:2], [expected] * 2, rtol=1e-3, atol=1e-7)
        np.testing.assert_allclose(unit[2:], [0.01] + [math.radians(2.0)] * 3, rtol=1e-6)
    with pytest.raises(ConfigError, match="lateral_step_per_error"):
        EnvConfig(lateral_step_per_error=0.5)                   # no fine unit: a tip on the axis could not move


def test_axial_unit_shrinks_to_the_goal_depth_in_the_last_step():
    """With ``axial_step_per_error`` 1 the axial unit is the tip's distance from the goal midway
    between the success depth and the bottom, within [fine, max]: a full-size step farther than one
    step from the goal, and two saturated descents from 83 mm deep end at the goal, assembled,
    where two full 10 mm steps end on the bottom."""
    fields = dict(task="square", backend="kinematic", action_space="cartesian")
    by_goal = make_env(**fields, axial_step_per_error=1.0)
    full = make_env(**fields)
    c = by_goal.config
    goal = -0.5 * (c.success_depth + c.hole_depth)
    hole_pos, hole_rot = jnp.asarray(c.hole_pos), jnp.eye(3)
    aligned = jnp.array(ALIGNED_20MM)  # 20 mm above the hole, aligned
    for height in (0.02, -0.05, -0.083, goal + 0.0001):
        q = kinematics.inverse_kinematics(hole_pos + jnp.array([0.0, 0.0, height]), hole_rot,
                                          aligned, iterations=60)[0]
        unit = np.asarray(by_goal.twist_per_action(q, hole_pos, hole_rot))
        expected = min(max(abs(height - goal), c.fine_axial_step), c.max_translation_step)
        assert unit[2] == pytest.approx(expected, rel=1e-3, abs=2e-6)
        np.testing.assert_allclose(np.delete(unit, 2), np.delete(np.asarray(
            full.twist_per_action(q, hole_pos, hole_rot)), 2), rtol=1e-6)
    # 83 mm deep: 93 mm after one full step; a second full one ends 3 mm past the bottom.
    q = kinematics.inverse_kinematics(hole_pos + jnp.array([0.0, 0.0, -0.083]), hole_rot,
                                      aligned, iterations=60)[0]
    down = jnp.zeros(6).at[2].set(-1.0)
    start = tuple(float(x) for x in q)
    for k, assembled in ((1.0, True), (0.0, False)):
        env = make_env(**fields, axial_step_per_error=k, start_qpos=start)
        state = env.step(env.step(env.reset(jax.random.PRNGKey(0)), down), down)
        assert bool(state.metrics["success"]) is assembled
        assert bool(state.metrics["collision"]) is not assembled
    with pytest.raises(ConfigError, match="axial_step_per_error"):
        EnvConfig(axial_step_per_error=-1.0)
    with pytest.raises(ConfigError, match="fine_axial_step"):
        EnvConfig(axial_step_per_error=1.0, fine_axial_step=0.0)


def test_cartesian_refinement_moves_the_joints_as_the_pseudo_inverse():
    """One pass of iterative refinement takes the damped-least-squares step to the undamped one
    (the pseudo-inverse of the Jacobian) where the arm is far from its singular start, and with it
    the drift of a 10 mm descent in the bore from 0.3 mm to a few hundredths of a millimetre."""
    from mjx_assembly.env.assembly import _limited_joint_step
    hole_pos, hole_rot = jnp.asarray(EnvConfig().hole_pos), jnp.eye(3)
    aligned = jnp.array(ALIGNED_20MM)
    q = kinematics.inverse_kinematics(hole_pos + jnp.array([0.0, 0.0, -0.04]), hole_rot, aligned,
                                      iterations=60)[0]
    twist = jnp.array([0.0, 0.0, -0.01, 0.0, 0.0, 0.0])
    exact = jnp.linalg.pinv(kinematics.tip_jacobian(q)) @ twist
    steps = {passes: _limited_joint_step(twist, q, 0.01, 1.0, passes) for passes in (0, 1)}
    np.testing.assert_allclose(steps[1], exact, atol=0.05 * float(jnp.max(jnp.abs(exact))))
    drift = {passes: float(jnp.linalg.norm(
        (kinematics.tip_pose(q + dq)[0] - kinematics.tip_pose(q)[0])[:2])) for passes, dq in steps.items()}
    assert drift[0] > 2e-4 and drift[1] < 5e-5, drift
    with pytest.raises(ConfigError, match="cartesian_refinement"):
        EnvConfig(cartesian_refinement=-1)


def test_cartesian_newton_puts_the_tip_on_the_pose_the_action_names():
    """One pass of correction on the forward kinematics (``cartesian_newton``) after the refined
    step takes a 10 mm descent with a 0.5° turn to its goal pose within micrometres, where the
    linear step alone ends tens of micrometres off (the arm's curvature): the goal written out in
    float64 numpy (Rodrigues), the pose reached from the MDH product."""
    from mjx_assembly.env.assembly import _limited_joint_step
    hole_pos, hole_rot = jnp.asarray(EnvConfig().hole_pos), jnp.eye(3)
    q = kinematics.inverse_kinematics(hole_pos + jnp.array([0.0, 0.0, -0.04]), hole_rot,
                                      jnp.array(ALIGNED_20MM), iterations=60)[0]
    omega = np.array([0.0, math.radians(0.5), 0.0])
    twist = jnp.asarray(np.concatenate([[0.0, 0.0, -0.01], omega]), jnp.float32)
    start = _mdh_chain(np.asarray(q, np.float64))[-1]
    k = np.array([[0, -omega[2], omega[1]], [omega[2], 0, -omega[0]], [-omega[1], omega[0], 0]])
    angle = np.linalg.norm(omega)
    turn = np.eye(3) + np.sin(angle) / angle * k + (1 - np.cos(angle)) / angle ** 2 * k @ k
    tip_offset = np.linalg.solve(start[:3, :3], np.asarray(kinematics.tip_pose(q)[0]) - start[:3, 3])
    goal_rot = turn @ start[:3, :3]
    goal_pos = start[:3, :3] @ tip_offset + start[:3, 3] + np.array([0.0, 0.0, -0.01])

    def miss(newton):
        dq = _limited_joint_step(twist, q, 0.01, 1.0, 1, newton)
        end = _mdh_chain(np.asarray(q + dq, np.float64))[-1]
        pos = end[:3, :3] @ tip_offset + end[:3, 3]
        rot = goal_rot @ end[:3, :3].T
        return np.linalg.norm(pos - goal_pos), np.arccos(np.clip((np.trace(rot) - 1) / 2, -1, 1))

    (pos0, rot0), (pos1, rot1) = miss(0), miss(1)
    assert pos0 > 1e-5 and pos1 < 1e-6 and rot1 < 1e-5, (pos0, rot0, pos1, rot1)
    with pytest.raises(ConfigError, match="cartesian_newton"):
        EnvConfig(cartesian_newton=-1)


def test_descent_drift_script_measures_the_corrected_steps_straighter():
    """benchmarks/descent_drift.py at gpu_rl's randomized hole poses: per pose, the refined step
    drifts less sideways and travels closer to the full 10 mm than the plain damped one, the
    refined step with the Newton correction less than a micrometre, and the lateral unit it reports
    is the fine one that has to cancel the drift."""
    script = load_script("benchmarks/descent_drift.py")
    env = preset("gpu_rl").env
    r = script.descent_drift(env, 2, 0.02, steps=("damped", "refinement 1", "refinement 1, newton 1"))
    assert np.all(r["drift/refinement 1"] < r["drift/damped"]), r
    assert np.all(np.abs(r["travel/refinement 1"] - 0.01) < np.abs(r["travel/damped"] - 0.01)), r
    assert np.all(r["drift/refinement 1, newton 1"] < 1e-6), r
    np.testing.assert_allclose(r["travel/refinement 1, newton 1"], 0.01, atol=1e-6)
    np.testing.assert_allclose(r["unit"], env.fine_lateral_step, rtol=1e-5)


def test_log_scale_shaping_pays_every_halving_alike():
    """With ``shaping_lateral_scale`` / ``shaping_angle_scale`` the potential falls by the log of
    the distance from the axis and of the orientation error: halving 100 mm pays as halving 2 mm
    (to within the scale), and the axial part stays the straight height over VS."""
    d0, a0 = 0.0002, math.radians(0.1)
    config = EnvConfig(shaping_target_depth=0.095, shaping_orientation=1.0,
                       shaping_lateral_scale=d0, shaping_angle_scale=a0)
    hole = jnp.zeros(3)

    def parts(lateral, height, degrees):
        rot = kinematics.quaternion_to_rotation(
            kinematics.axis_angle_quaternion([1.0, 0.0, 0.0], math.radians(degrees)))
        geo = rewards.geometry(jnp.array([lateral, 0.0, height]), rot, hole, jnp.eye(3), config)
        return [float(p) for p in rewards.potential_parts(geo, config)]

    pos, rot = parts(0.001, 0.02, 1.0)
    assert pos == pytest.approx(-math.log1p(0.001 / d0) - 0.115 / config.virtual_space_radius, rel=1e-5)
    assert rot == pytest.approx(-math.log1p(1.0 / 0.1), rel=1e-4)
    far = parts(0.05, 0.0, 40.0)[0] - parts(0.1, 0.0, 40.0)[0]
    near = parts(0.001, 0.0, 40.0)[0] - parts(0.002, 0.0, 40.0)[0]
    assert far == pytest.approx(math.log(2), rel=0.01) and near == pytest.approx(math.log(2), rel=0.15)
    assert parts(0.0, 0.0, 40.0)[1] - parts(0.0, 0.0, 80.0)[1] == pytest.approx(math.log(2), rel=0.01)
    with pytest.raises(ConfigError, match="shaping_angle_scale"):
        EnvConfig(shaping_angle_scale=a0)                       # no orientation term to scale


def test_local_shaping_splits_the_shaping_term_between_the_agents():
    """Each agent's local reward gains its own part of the potential-based shaping (position for
    agent 1, orientation for agent 2), and the two parts add up to the global shaping term."""
    settings = dict(CURRICULUM_ENV, shaping_potential=10.0, shaping_orientation=2.0,
                    shaping_target_depth=0.095)
    plain = make_env(task="square", **settings)
    split = make_env(task="square", **settings, local_shaping=True)
    keys = jax.random.split(jax.random.PRNGKey(5), 16)
    actions = jax.random.uniform(jax.random.PRNGKey(6), (16, 6), minval=-1.0, maxval=1.0)

    def first_step(env):
        def one(key, action):
            state = env.reset_with_hole(*env.reset_inputs(key), difficulty=jnp.float32(0.6),
                                        paper_prob=jnp.float32(0.0))
            return env.step(state, action)
        return jax.jit(jax.vmap(one))(keys, actions)

    a, b = first_step(plain), first_step(split)
    np.testing.assert_array_equal(np.asarray(a.reward), np.asarray(b.reward))
    added = np.asarray(b.info["local_rewards"] - a.info["local_rewards"])
    shaping = np.asarray(a.metrics["reward/shaping"])
    assert np.abs(shaping).max() > 1e-3                                  # something to split
    np.testing.assert_allclose(added.sum(axis=1), shaping, rtol=1e-4, atol=1e-5)
    assert np.abs(added[:, 1]).max() > 1e-4                              # the rotation agent's part
