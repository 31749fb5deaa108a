"""Uncertainty (issue 18): the physical hole vs the observed one, F/T noise and the wrench in the
observation, friction and servo randomization, the admittance and chamfer options, the search
baseline and eval.py's pose-error flags."""

import functools
import json
import math
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_assembly import ConfigError, EnvConfig, make_env
from mjx_assembly.agents.algorithms import layout_for_env
from mjx_assembly.commands import eval as eval_command
from mjx_assembly.env import compliance, kinematics, scene, uncertainty
from mjx_assembly.env.expert import make_expert
from mjx_assembly.env.search import SearchConfig, make_search
from mjx_assembly.eval import robustness
from mjx_assembly.eval.config import EvalConfig, eval_env_config
from mjx_assembly.eval.policies import load_run
from mjx_assembly.eval.rollout import evaluate_policy, rollout

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ALIGNED_20MM = (0.0, 0.30343, -0.27476, 0.0, 1.54214, 1.570796)
"""Joint angles with the tip aligned 20 mm above the default hole."""
DEFAULT_INFO = {"rng", "step", "target", "prev_ft", "hole_pos", "hole_rot", "prev_potential",
                "episode_return", "next_obs", "terminated", "truncated", "local_rewards"}


@pytest.mark.parametrize("field, value, needs", [
    ("hole_lateral_error", -0.001, "hole_lateral_error must lie in"),
    ("hole_lateral_error", 0.05, "hole_lateral_error must lie in"),
    ("hole_axial_error", float("nan"), "hole_axial_error must be a finite number"),
    ("hole_tilt_error", math.radians(30), "hole_tilt_error must lie in"),
    ("hole_yaw_error", -0.1, "hole_yaw_error must lie in"),
    ("pose_error_distribution", "gaussian", "pose_error_distribution must be 'fixed' or 'uniform'"),
    ("ft_noise_force", -1.0, "ft_noise_force must lie in"),
    ("ft_noise_torque", 5.0, "ft_noise_torque must lie in"),
    ("friction_range", 1.0, "friction_range must lie in [0, 1)"),
    ("contact_friction", 0.0, "contact_friction must lie in (0, 2]"),
    ("contact_friction", 3.0, "contact_friction must lie in (0, 2]"),
    ("servo_gain_range", -0.2, "servo_gain_range must lie in [0, 1)"),
    ("obs_wrench", 1, "obs_wrench must be True or False"),
    ("obs_wrench_history", 20, "obs_wrench_history must lie in [0, 16]"),
    ("obs_wrench_history", 1.5, "obs_wrench_history needs an integer"),
    ("admittance_stiffness", (1.0,), "admittance_stiffness needs (translation, rotation)"),
    ("admittance_stiffness", (-1.0, 1.0), "admittance_stiffness must be >= 0"),
    ("admittance_damping", (0.0, 1.0), "admittance_damping must be > 0"),
    ("hole_chamfer", -0.001, "hole_chamfer must lie in"),
    ("hole_chamfer", 0.01, "hole_chamfer must lie in"),
])
def test_each_new_field_is_validated(field, value, needs):
    with pytest.raises(ConfigError, match=needs.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
        EnvConfig(**{field: value})


def test_option_combinations_that_cannot_work_are_refused():
    for field, value in (("admittance", True), ("friction_range", 0.2), ("servo_gain_range", 0.1),
                         ("contact_friction", 0.3)):
        with pytest.raises(ConfigError, match=f"{field} needs backend 'mjx'"):
            EnvConfig(backend="kinematic", **{field: value})
    with pytest.raises(ConfigError, match="admittance needs ft_load_compensation"):
        EnvConfig(admittance=True, ft_load_compensation=False)
    with pytest.raises(ConfigError, match="hole_chamfer applies to the square hole"):
        EnvConfig(task="round", hole_chamfer=0.001)


def test_defaults_add_nothing_to_the_state():
    config = EnvConfig()
    assert not (config.pose_uncertain or config.keeps_ft_reading or config.randomizes_physics
                or config.admittance or config.hole_chamfer)
    env = make_env(task="square", backend="kinematic")
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    assert set(state.info) == DEFAULT_INFO and env.obs_size == 15
    # The scene keeps the paper's geometry: five box slabs for the square hole.
    walls = [env.mj_model.geom(i).name for i in range(env.mj_model.ngeom) if env.mj_model.geom_conaffinity[i]]
    assert walls == ["wall_x+", "wall_y+", "wall_x-", "wall_y-", "bottom"]


def _expert_rollout(env, steps, pose_error=None, n=3):
    """Observations [steps + 1, n, S] and done flags [steps, n] of the expert, one scan."""
    policy = make_expert(env)
    kw = {} if pose_error is None else {"pose_error": pose_error}

    @functools.partial(jax.jit, compiler_options=env.compiler_options)
    def run(keys):
        state = jax.vmap(lambda k: env.reset_with_hole(*env.reset_inputs(k), **kw))(keys)

        def body(state, _):
            state = jax.vmap(env.step)(state, jax.vmap(policy)(state))
            return state, (state.obs, state.done)
        obs, done = jax.lax.scan(body, state, None, length=steps)[1]
        return jnp.concatenate([state.obs[None], obs]), done

    obs, done = jax.device_get(run(jax.random.split(jax.random.PRNGKey(4), n)))
    return np.asarray(obs), np.asarray(done)


def test_an_error_of_size_zero_changes_no_trajectory():
    """The machinery on, every size 0: the expert's trajectories are today's."""
    base = dict(backend="kinematic", hole_pos_range=(0.1, 0.1), hole_tilt=math.radians(45), max_episode_steps=120)
    plain = make_env(task="square", **base)
    uncertain = make_env(task="square", hole_lateral_error=0.002, hole_tilt_error=0.02, **base)
    obs_a, done_a = _expert_rollout(plain, 100)
    obs_b, done_b = _expert_rollout(uncertain, 100, pose_error=jnp.zeros(4))
    np.testing.assert_allclose(obs_a, obs_b, atol=2e-6)
    np.testing.assert_array_equal(done_a, done_b)
    assert done_a.any(axis=0).all()


def _angle_between_axes(rot_a, rot_b):
    return np.degrees(np.arccos(np.clip(np.einsum("...i,...i", rot_a[..., :, 2], rot_b[..., :, 2]), -1, 1)))


def test_the_physical_hole_moves_and_the_observation_keeps_the_nominal_pose():
    env = make_env(task="square", backend="kinematic", hole_lateral_error=0.001, hole_tilt_error=math.radians(1.0),
                   hole_pos_range=(0.1, 0.1), max_episode_steps=150)
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), 16))
    info = jax.device_get(state.info)
    observed, physical = info["obs_hole_pos"], info["hole_pos"]
    rel = np.einsum("nji,nj->ni", info["obs_hole_rot"], physical - observed)  # in the observed frame
    np.testing.assert_allclose(np.linalg.norm(rel[:, :2], axis=1), 1e-3, rtol=1e-4)
    np.testing.assert_allclose(rel[:, 2], 0.0, atol=1e-7)
    np.testing.assert_allclose(_angle_between_axes(info["obs_hole_rot"], info["hole_rot"]), 1.0, rtol=1e-3)
    assert np.ptp(np.arctan2(rel[:, 1], rel[:, 0])) > 2.0  # directions drawn per episode
    # The observation holds the observed pose; the body the contacts would use, the physical one.
    np.testing.assert_allclose(np.asarray(state.obs)[:, env.obs_layout["P_G"]], observed, atol=1e-7)
    np.testing.assert_allclose(np.asarray(state.data.mocap_pos)[:, 0], physical, atol=1e-7)
    # The expert steers for the observed hole, and the success and wall tests judge the physical
    # one: 1 mm off, every rigid-wall trial collides; the same hole known exactly, all assemble.
    exact = make_env(task="square", backend="kinematic", hole_pos_range=(0.1, 0.1), max_episode_steps=150)
    for e, want in ((env, "collision"), (exact, "success")):
        outcome = _first_outcomes(e, 150)
        assert outcome == [want] * 4, (e.config.hole_lateral_error, outcome)


def _first_outcomes(env, steps, keys=None, act=None):
    """How each episode, one per key (default: four), first ended (None: it did not end in
    ``steps``), in one compiled rollout. ``act`` maps the batch of states to their actions
    (default: the expert in every env)."""
    keys = jax.random.split(jax.random.PRNGKey(2), 4) if keys is None else keys
    act = jax.vmap(make_expert(env)) if act is None else act

    @functools.partial(jax.jit, compiler_options=env.compiler_options)
    def run(keys):
        def body(state, _):
            state = jax.vmap(env.step)(state, act(state))
            return state, (state.done, state.metrics["success"], state.metrics["collision"])
        return jax.lax.scan(body, jax.vmap(env.reset)(keys), None, length=steps)[1]

    done, success, collision = jax.device_get(run(keys))
    outcome = []
    for i in range(len(keys)):
        ends = np.flatnonzero(done[:, i])
        t = ends[0] if len(ends) else None
        outcome.append(None if t is None else "success" if success[t, i] else
                       "collision" if collision[t, i] else "other")
    return outcome


def test_uniform_errors_stay_within_their_sizes_and_yaw_turns_about_the_axis():
    env = make_env(task="square", backend="kinematic", hole_lateral_error=0.002, hole_axial_error=0.001,
                   hole_yaw_error=math.radians(3.0), pose_error_distribution="uniform")
    info = jax.device_get(jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(1), 64)).info)
    error = info["hole_error"]
    lateral = np.linalg.norm(error[:, :2], axis=1)
    assert lateral.max() <= 0.002 and lateral.min() < 0.0005
    assert np.abs(error[:, 2]).max() <= 0.001 and (error[:, 2] > 0).any() and (error[:, 2] < 0).any()
    assert np.abs(error[:, 5]).max() <= math.radians(3.0)
    # Yaw alone keeps the axis.
    np.testing.assert_allclose(_angle_between_axes(info["obs_hole_rot"], info["hole_rot"]), 0.0, atol=0.01)


def test_the_wrench_in_the_observation_with_noise_and_history():
    env = make_env(task="square", backend="kinematic", obs_wrench=True, obs_wrench_rate=True, obs_wrench_history=2,
                   ft_noise_force=1.0, ft_noise_torque=0.01)
    assert env.obs_size == 15 + 6 + 6 + 12
    for name in ("wrench", "wrench_rate", "wrench_history"):
        idx = env.obs_layout[name]
        assert all(set(idx.tolist()) <= set(a.tolist()) for a in env.agent_obs_indices), name
    step = jax.jit(env.step)
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    scale = uncertainty.reading_scale(env.config)
    seen = []
    for _ in range(40):
        previous = np.asarray(state.obs)[env.obs_layout["wrench"]]
        state = step(state, jnp.zeros(6))
        wrench = np.asarray(state.obs)[env.obs_layout["wrench"]]
        history = np.asarray(state.obs)[env.obs_layout["wrench_history"]].reshape(2, 6)
        np.testing.assert_allclose(history[0], previous, atol=1e-6)
        np.testing.assert_allclose(np.asarray(state.obs)[env.obs_layout["wrench_rate"]], wrench - previous, atol=1e-5)
        reading, rate = env.wrench_reading(state)
        np.testing.assert_allclose(np.asarray(reading) / scale, wrench, rtol=1e-5, atol=1e-6)
        seen.append(np.asarray(reading))
    # The toy has no contact: what is left is the noise, at its configured size.
    std = np.stack(seen).std(axis=0)
    np.testing.assert_allclose(std[:3], 1.0, rtol=0.35)
    np.testing.assert_allclose(std[3:], 0.01, rtol=0.35)
    assert float(state.metrics["force_rate"]) == 0.0  # the collision test reads the clean wrench


def test_the_privileged_pose_is_the_critics_alone_and_measured_from_the_physical_hole():
    """``obs_privileged_pose``: the tip against the hole it really meets, in S for the global
    critic and in no actor's input; its numbers against a numpy frame change of the tip pose."""
    env = make_env(task="square", backend="kinematic", obs_relative_pose=True, obs_privileged_pose=True,
                   hole_lateral_error=0.001, hole_tilt_error=math.radians(1.0))
    plain = make_env(task="square", backend="kinematic", obs_relative_pose=True)
    assert env.obs_size == plain.obs_size + 12
    privileged = set(np.concatenate([env.obs_layout[k] for k in env.obs_layout if k.startswith("privileged_")]))
    assert len(privileged) == 12
    rest = set(range(env.obs_size)) - privileged
    for algo in ("dmddpg", "maddpg", "ddpg"):
        layout = layout_for_env(algo, env)
        seen = {int(i) for ix, m in zip(layout.obs_indices, layout.obs_mask) for i in ix[m > 0]}
        assert seen == rest, algo
    keys = jax.random.split(jax.random.PRNGKey(3), 8)
    state = jax.jit(jax.vmap(env.reset))(keys)
    step = jax.jit(jax.vmap(env.step))
    for _ in range(3):
        state = step(state, 0.3 * jax.random.uniform(jax.random.PRNGKey(4), (8, 6), minval=-1.0))
    obs, info = np.asarray(state.obs, np.float64), jax.device_get(state.info)
    tip_pos, tip_rot = jax.vmap(kinematics.tip_pose)(jax.vmap(env.joint_angles)(state))
    for i in range(8):
        hole_rot = np.asarray(info["hole_rot"][i], np.float64)
        rel = hole_rot.T @ (np.asarray(tip_pos[i], np.float64) - info["hole_pos"][i])
        np.testing.assert_allclose(obs[i, env.obs_layout["privileged_tip_in_hole"]], rel, atol=2e-6)
        np.testing.assert_allclose(obs[i, env.obs_layout["privileged_tip_in_hole_fine"]],
                                   np.tanh(rel / env.config.obs_fine_position), atol=2e-4)
        # The rotation error's size is the angle between tip and physical hole.
        cos = np.clip(0.5 * (np.trace(hole_rot.T @ np.asarray(tip_rot[i], np.float64)) - 1.0), -1.0, 1.0)
        np.testing.assert_allclose(np.linalg.norm(obs[i, env.obs_layout["privileged_rotation_error"]]),
                                   np.arccos(cos), atol=1e-4)
        # The actors' entries stay the observed hole's, 1 mm and 1 degree from the physical one.
        obs_rot = np.asarray(info["obs_hole_rot"][i], np.float64)
        seen = obs_rot.T @ (np.asarray(tip_pos[i], np.float64) - info["obs_hole_pos"][i])
        np.testing.assert_allclose(obs[i, env.obs_layout["tip_in_hole"]], seen, atol=2e-6)
        np.testing.assert_allclose(np.linalg.norm(info["obs_hole_pos"][i] - info["hole_pos"][i]), 0.001, rtol=1e-3)
        assert np.linalg.norm(seen - rel) > 0.001
    # Without a pose error the privileged entries repeat the observed ones.
    exact = make_env(task="square", backend="kinematic", obs_relative_pose=True, obs_privileged_pose=True)
    obs = np.asarray(jax.jit(exact.reset)(jax.random.PRNGKey(0)).obs)
    for name in ("tip_in_hole", "tip_in_hole_fine", "rotation_error", "rotation_error_fine"):
        np.testing.assert_allclose(obs[exact.obs_layout[f"privileged_{name}"]], obs[exact.obs_layout[name]])


@pytest.mark.parametrize("task", ["square", "round"])
def test_contact_friction_is_the_friction_of_every_shaft_hole_contact(task):
    """MuJoCo gives a contact the larger friction of its two geoms: the shaft and every geom it can
    touch carry ``contact_friction``, so that is the contact's (and the default keeps the 1.0 the
    hole's geoms always had)."""
    for mu in (1.0, 0.3):
        m = scene.build_model(EnvConfig(task=task, contact_friction=mu))
        shaft = m.geom_contype > 0
        touched = m.geom_conaffinity > 0
        assert shaft.sum() == 1 and touched.sum() >= 5
        np.testing.assert_allclose(m.geom_friction[shaft | touched, 0], mu)


def test_friction_and_servo_gains_per_episode():
    env = make_env(task="square", friction_range=0.5, servo_gain_range=0.2)
    info = jax.device_get(jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(0), 32)).info)
    assert 0.5 <= info["friction_scale"].min() < 0.8 and 1.2 < info["friction_scale"].max() <= 1.5
    assert info["servo_gain_scale"].shape == (32, 6)
    assert 0.8 <= info["servo_gain_scale"].min() and info["servo_gain_scale"].max() <= 1.2
    factors = {"friction_scale": jnp.float32(0.5), "servo_gain_scale": jnp.arange(1.0, 7.0)}
    model = uncertainty.episode_model(env.mjx_model, factors, env._contact_geoms, env._actuator_ids)
    m = env.mj_model
    np.testing.assert_allclose(np.asarray(model.geom_friction)[env._contact_geoms, 0],
                               0.5 * m.geom_friction[env._contact_geoms, 0], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(model.actuator_gainprm)[:, 0], np.arange(1, 7) * m.actuator_gainprm[:, 0], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(model.actuator_biasprm)[:, 1], np.arange(1, 7) * m.actuator_biasprm[:, 1], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(model.geom_friction)[:, 1:], m.geom_friction[:, 1:], rtol=1e-6)


def test_mjx_places_the_physical_hole_and_observes_the_nominal_one():
    env = make_env(task="square", hole_lateral_error=0.0015, hole_tilt_error=math.radians(0.5))
    state = jax.jit(env.reset)(jax.random.PRNGKey(3))
    info = jax.device_get(state.info)
    mocap = env._mocap_id
    np.testing.assert_allclose(np.asarray(state.data.mocap_pos)[mocap], info["hole_pos"], atol=1e-7)
    np.testing.assert_allclose(np.asarray(state.data.mocap_quat)[mocap],
                               np.asarray(kinematics.rotation_to_quaternion(jnp.asarray(info["hole_rot"]))),
                               atol=5e-6)
    np.testing.assert_allclose(np.linalg.norm(info["hole_pos"] - info["obs_hole_pos"]), 0.0015, rtol=1e-4)
    np.testing.assert_allclose(np.asarray(state.obs)[env.obs_layout["P_G"]], info["obs_hole_pos"], atol=1e-7)
    np.testing.assert_allclose(np.asarray(state.obs)[env.obs_layout["q_G"]],
                               np.asarray(kinematics.rotation_to_quaternion(jnp.asarray(info["obs_hole_rot"]))),
                               atol=5e-6)
    # The arm's joints out of MJX's qpos, of one state or of a recorded trace.
    np.testing.assert_allclose(np.asarray(env.joint_angles(state)), env.config.start_qpos, atol=1e-6)
    trace = np.stack([np.asarray(state.data.qpos)] * 3)
    np.testing.assert_array_equal(np.asarray(env.joint_angles_of(jnp.asarray(trace))),
                                  np.stack([np.asarray(env.joint_angles(state))] * 3))


def test_chamfer_geometry():
    """Rays from the bore's axis outwards meet the walls at the half width below the chamfer and
    along the 45° slope within it."""
    config = EnvConfig(hole_chamfer=0.001)
    m = scene.build_model(config)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    entrance, half = d.mocap_pos[0].copy(), config.hole_width / 2
    hit = np.zeros(1, np.int32)
    for z in (-0.005, -0.0012, -0.0008, -0.0005, -0.0002):
        for direction in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0)):
            dist = mujoco.mj_ray(m, d, entrance + np.array([0, 0, z]), np.array(direction, float), None, 1, -1, hit)
            np.testing.assert_allclose(dist - half, max(0.0, z + 0.001), atol=2e-6)
    assert mujoco.mj_ray(m, d, entrance + np.array([0, 0, 0.0005]), np.array([1.0, 0, 0]), None, 1, -1, hit) < 0


def test_admittance_parts():
    # The moment about the tip of a force applied at the centre of mass.
    force = jnp.array([0.0, 0.0, 2.0])
    wrench = compliance.contact_wrench_at_tip(jnp.concatenate([jnp.zeros(3), force]),
                                              com=jnp.array([0.01, 0.0, 0.1]), tip=jnp.zeros(3))
    np.testing.assert_allclose(wrench, [0, 0, 2, 0, -0.02, 0], atol=1e-7)
    config = EnvConfig(admittance=True, admittance_stiffness=(100.0, 1.0), admittance_damping=(1000.0, 10.0))
    update = compliance.make_update(config)
    x = jnp.zeros(6)
    for _ in range(20000):  # 100 s: settles at W / K
        x = update(x, jnp.array([1.0, 0, 0, 0, 0, 0.1]))
    np.testing.assert_allclose(x, [0.01, 0, 0, 0, 0, 0.1], rtol=1e-3, atol=1e-9)
    env = make_env(task="square", admittance=True)
    assert env.reset(jax.random.PRNGKey(0)).info["compliance"].shape == (6,)


def test_robustness_grid_cells():
    assert robustness.grid_cells() == [(0.0, 0.0), (0.25, 0.0), (0.5, 0.0), (1.0, 0.0), (2.0, 0.0),
                                       (0.0, 0.5), (0.0, 1.0), (0.0, 2.0)]
    assert len(robustness.grid_cells(full=True)) == 20
    sizes, cell = robustness.trial_sizes([(0.0, 0.0), (1.0, 2.0)], 3)
    assert sizes.shape == (6, 4) and cell.tolist() == [0, 0, 0, 1, 1, 1]
    np.testing.assert_allclose(sizes[3], [0.001, 0.0, math.radians(2.0), 0.0], rtol=1e-6)
    with pytest.raises(ConfigError, match=">= 0"):
        robustness.grid_cells((-1.0,), (0.0,))


def _eval(*args, check=True):
    proc = subprocess.run([sys.executable, os.path.join(ROOT, "eval.py"), *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=600,
                          env={**os.environ, "JAX_PLATFORMS": "cpu"})
    if check:
        assert proc.returncode == 0, proc.stderr[-2000:]
    return proc


def test_eval_cli_pose_error_and_robustness(tmp_path):
    out = tmp_path / "grid"
    _eval("--policy", "expert", "search", "--backend", "kinematic", "--robustness", "--robustness-mm", "0,1",
          "--robustness-deg", "0", "--trials", "2", "--max-steps", "200", "--out", str(out))
    data = json.loads((out / "eval.json").read_text())
    cells = {(r["label"], r["pose_error_mm"], r["pose_error_deg"]): r["summary"] for r in data["results"]}
    assert set(cells) == {(p, mm, 0.0) for p in ("Expert", "Expert + F/T search") for mm in (0.0, 1.0)}
    # The toy's rigid walls: exact pose assembles, 1 mm off collides (no forces to search with).
    assert cells[("Expert", 0.0, 0.0)]["successes"] == 2 and cells[("Expert", 1.0, 0.0)]["collision_rate"] == 1.0
    assert data["results"][1]["env_config"]["hole_lateral_error"] == pytest.approx(0.001)
    assert "## Robustness to the hole pose error, square hole" in (out / "eval.md").read_text()
    header = (out / "trials.csv").read_text().splitlines()[0]
    assert "pose_error_mm" in header and "pose_error_deg" in header

    single = tmp_path / "single"
    _eval("--policy", "expert", "--backend", "kinematic", "--pose-error-mm", "1", "--trials", "2",
          "--max-steps", "200", "--out", str(single))
    result = json.loads((single / "eval.json").read_text())["results"][0]
    assert result["summary"]["collision_rate"] == 1.0 and result["pose_error_mm"] == 1.0
    assert result["env_config"]["hole_lateral_error"] == pytest.approx(0.001)


def test_eval_cli_refuses_bad_pose_error_options_in_one_line(tmp_path, capsys):
    """eval.py's own main, in this process: exit 2 and one line naming the option."""
    for args, message in ((["--pose-error-mm", "-1"], "--pose-error-mm must be"),
                          (["--robustness-mm", "1"], "--robustness-mm needs --robustness"),
                          (["--robustness", "--pose-error-deg", "1"], "leave out --pose-error-mm"),
                          (["--robustness", "--robustness-deg", "a"], "comma-separated numbers"),
                          (["--env", "nonsense"], "--env expects FIELD=VALUE"),
                          (["--env", "hole_chamfer=0.5", "--backend", "kinematic"], "hole_chamfer must lie in")):
        with pytest.raises(SystemExit) as exit_:
            raise SystemExit(eval_command.main(["--policy", "expert", "--trials", "1", "--out",
                                                str(tmp_path / "bad"), *args]))
        err = capsys.readouterr().err.strip()
        assert exit_.value.code == 2 and len(err.splitlines()) == 1, err
        assert message in err and "Traceback" not in err, err


@pytest.mark.slow
def test_search_assembles_where_the_expert_collides_on_mjx():
    """MJX, hole 1 mm off sideways in a random direction, from 20 mm above it: the expert lands on
    the top face at 50 mm/s and collides; the search pecks, finds the hole and assembles.

    One trial of the expert and three of the search, the first on the expert's hole, in one
    compiled rollout. A single trial is not a rate: at 1 mm the search's first peck can drop the
    shaft in at the edge of the 0.4 mm free play, and whether the wall is then met on the way down
    depends on the last bits of the physics (PRNGKey(0) alone collided on one CPU and assembled on
    another). On the development CPU, 8 directions each: expert 8/8 collisions, search 8/8
    successes within 200 steps (3 of them after step 120)."""
    steps = 200
    env = make_env(task="square", start_qpos=ALIGNED_20MM, hole_lateral_error=0.001,
                   max_episode_steps=steps)
    expert, search = make_expert(env), make_search(env)
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    keys = jnp.concatenate([keys[:1], keys])
    uses_search = jnp.asarray([False, True, True, True])

    def act(states):
        return jax.vmap(lambda s, b: jnp.where(b, search(s), expert(s)))(states, uses_search)

    outcome = _first_outcomes(env, steps, keys, act)
    assert outcome[0] == "collision", outcome
    assert outcome[1:].count("success") >= 2, outcome


def test_search_follower_needs_the_admittance():
    """``follow_wall`` reads the admittance's offset: without ``EnvConfig.admittance`` there is
    none, and the search refuses rather than follow zeros."""
    env = make_env(task="square", backend="kinematic")
    with pytest.raises(ConfigError, match="follow_wall .*needs EnvConfig.admittance"):
        make_search(env, SearchConfig(follow_wall=0.2))
    make_search(env, SearchConfig())


@pytest.mark.slow
def test_search_follower_turns_the_shaft_to_a_tilted_bore_on_mjx():
    """MJX, admittance, the physical hole's axis 1° off the observed one, the bore slow from 20 mm
    down (0.1 mm per step, contact friction 0.3): the plain search descends upright until the
    tilted wall stops it, while ``follow_wall`` leans the shaft towards the bore's axis. One trial
    each, in one compiled scan; on the development CPU the follower was at 0.67° by step 400 of
    an episode from the paper's start and assembled 4/4 (``benchmarks/RESULTS.md``, session 24)."""
    steps = 360
    env = make_env(task="square", start_qpos=ALIGNED_20MM, hole_tilt_error=math.radians(1.0),
                   admittance=True, contact_friction=0.3, max_episode_steps=1000)
    slow = dict(slow_bore_depth=0.02, slow_bore_speed=0.0001)
    plain = make_search(env, SearchConfig(**slow))
    follow = make_search(env, SearchConfig(follow_wall=0.2, follow_depth=0.02, **slow))
    follows = jnp.asarray([False, True])

    @functools.partial(jax.jit, compiler_options=env.compiler_options)
    def run(keys):
        def body(state, _):
            action = jax.vmap(lambda s, f: jnp.where(f, follow(s), plain(s)))(state, follows)
            state = jax.vmap(env.step)(state, action)
            return state, (state.done, state.metrics["orientation_error"], state.metrics["depth"])
        return jax.lax.scan(body, jax.vmap(env.reset)(keys), None, length=steps)[1]

    key = jax.random.PRNGKey(0)
    done, angle, depth = jax.device_get(run(jnp.stack([key, key])))
    angle = np.degrees(angle)
    live = [slice(0, np.flatnonzero(done[:, i])[0] if done[:, i].any() else steps) for i in range(2)]
    assert not done[:, 1].any(), "the follower's episode ended early"
    assert depth[live[1], 1].max() > 0.04, depth[live[1], 1].max()
    assert angle[live[0], 0].min() > 0.95, angle[live[0], 0].min()  # the plain search never turns
    assert angle[-1, 1] < 0.85, angle[-1, 1]


def test_search_slows_in_the_bore_below_its_slow_depth():
    """``slow_bore_depth``: the search's descent in the bore is ``bore_speed`` down to that depth
    and ``slow_bore_speed`` below it (kinematic toy, exact pose: no contact changes the motion)."""
    env = make_env(task="square", backend="kinematic", max_episode_steps=200)
    cfg = SearchConfig(slow_bore_depth=0.01, slow_bore_speed=0.0001)
    keys = jax.random.split(jax.random.PRNGKey(0), 1)
    _, trace = rollout(env, make_search(env, cfg), keys, 150, 50, record=True)
    depth = trace["depth"][0][trace["live"][0]]
    step = np.diff(depth)
    in_bore = depth[1:] > cfg.bore_depth + 0.002
    fast = in_bore & (depth[:-1] < cfg.slow_bore_depth - 0.002)
    slow = in_bore & (depth[:-1] > cfg.slow_bore_depth + 0.0002)
    assert fast.any() and slow.sum() >= 10, (fast.sum(), slow.sum())
    assert step[fast].max() > 0.0015, step[fast]
    np.testing.assert_allclose(step[slow], 1e-4, atol=2e-5)


# The shipped actors trained from reward alone with the hole's pose error, each with a snapshot of
# its own run that has lost the skill and scores 0 of 16 in the tested cell (eval seed 0): the
# square's online chunk 60 (session 42: it hovers, all timeouts), the round's online chunk 30
# (session 41, before it first assembled).
SHIPPED_UNCERTAIN = ["dmddpg_square_rl_gpu_mjx_uncertain", "dmddpg_round_rl_gpu_mjx_uncertain"]


@pytest.mark.slow
@pytest.mark.parametrize("folder", SHIPPED_UNCERTAIN)
def test_shipped_uncertain_actor_learnt_from_reward_alone_assembles_half_a_millimetre_off_on_mjx(folder):
    """checkpoints/dmddpg_{square,round}_rl_gpu_mjx_uncertain (sessions 42 and 41): trained on
    MJX from reward alone with the hole's pose error; with the physical hole 0.5 mm sideways (eval
    seed 0, 1 N of F/T noise) the square one got 15 of 16 and the round one 15 of 16 (their
    eval_cpu_mjx_seed0/eval.md). Four trials of that cell, 120 steps (they assemble in 71-80): an
    actor that has lost the skill gets none; the bound leaves a trial or two to another CPU's
    rounding of the contacts."""
    run = load_run(os.path.join(ROOT, "checkpoints", folder))
    trained = run.train_config
    assert trained.expert_fraction == 0 and trained.agent.bc_weight == 0
    assert trained.env.backend == "mjx" and trained.env.obs_wrench and trained.env.admittance
    assert (trained.env.hole_lateral_error, trained.env.hole_tilt_error) == pytest.approx((0.001, 0.01745))
    env = make_env(eval_env_config(trained.env, 1).replace(hole_lateral_error=0.0005, ft_noise_force=1.0))
    records = evaluate_policy(env, run.policy(), EvalConfig(trials=4, max_steps=120))
    assert records["success"].sum() >= 2, records
