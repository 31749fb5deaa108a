"""JAX kinematics against the MDH product of Table 1, MuJoCo's model and Eq 31/33."""

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_assembly.env import kinematics, scene
from mjx_assembly.env.config import EnvConfig


def _mdh_numpy(alpha, a, theta, d):
    ca, sa, ct, st = np.cos(alpha), np.sin(alpha), np.cos(theta), np.sin(theta)
    return np.array([[ct, -st, 0, a], [st * ca, ct * ca, -sa, -d * sa],
                     [st * sa, ct * sa, ca, d * ca], [0, 0, 0, 1]])


def _mdh_chain(q):
    """Eq 6-7 written out independently in float64 numpy: one frame per link."""
    frames, t = [], np.eye(4)
    for (alpha, a, offset, d), qi in zip(kinematics.MDH_TABLE, q):
        t = t @ _mdh_numpy(alpha, a, qi + offset, d)
        frames.append(t.copy())
    return frames


@pytest.fixture(scope="module")
def model():
    return scene.build_model(EnvConfig(task="square"))


def test_tip_pose_matches_eq31_at_zero():
    pos, rot = kinematics.tip_pose(jnp.zeros(6))
    np.testing.assert_allclose(pos, [0.0, 1.3, 1.19], atol=1e-6)
    r_m = np.array([[0, -1, 0], [0, 0, -1], [1, 0, 0]])
    np.testing.assert_allclose(rot, r_m, atol=1e-6)


def test_quaternion_of_eq31_matches_eq33_up_to_convention():
    # Eq 12-13 applied to Eq 31's R_M give (0.5, 0.5, -0.5, 0.5); Eq 33 prints its conjugate
    # (0.5, -0.5, 0.5, -0.5), the same rotation in the passive convention. |q_M . q_G| = 0.5 either way.
    _, rot = kinematics.tip_pose(jnp.zeros(6))
    q = np.asarray(kinematics.rotation_to_quaternion(rot))
    np.testing.assert_allclose(q, [0.5, 0.5, -0.5, 0.5], atol=1e-6)
    eq33 = np.array([0.5, -0.5, 0.5, -0.5])
    np.testing.assert_allclose(q * np.array([1, -1, -1, -1]), eq33, atol=1e-6)
    assert abs(abs(q @ np.array([1.0, 0, 0, 0])) - 0.5) < 1e-6


def test_mujoco_body_frames_equal_mdh_product(model):
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(model.jnt_range[:, 0], model.jnt_range[:, 1])
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for i, frame in enumerate(_mdh_chain(q), start=1):
            body = data.body(f"link{i}")
            np.testing.assert_allclose(body.xpos, frame[:3, 3], atol=1e-9)
            np.testing.assert_allclose(body.xmat.reshape(3, 3), frame[:3, :3], atol=1e-9)


def test_jax_fk_matches_mujoco_shaft_tip(model):
    data = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    for _ in range(50):
        q = rng.uniform(model.jnt_range[:, 0], model.jnt_range[:, 1])
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        pos, rot = kinematics.tip_pose(jnp.asarray(q, jnp.float32))
        site = data.site("shaft_tip")
        assert np.abs(np.asarray(pos) - site.xpos).max() < 1e-5
        assert np.abs(np.asarray(rot) - site.xmat.reshape(3, 3)).max() < 1e-5


def test_quaternion_roundtrip_and_sign():
    rng = np.random.default_rng(2)
    for _ in range(100):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        rot = kinematics.quaternion_to_rotation(jnp.asarray(q))
        back = np.asarray(kinematics.rotation_to_quaternion(rot))
        assert back[0] >= 0
        np.testing.assert_allclose(back, q * np.sign(q[0]), atol=2e-5)
    # Near a half turn (w ~ 0) the fallback branch must still return the right rotation.
    half_turn = kinematics.quaternion_to_rotation(jnp.array([1e-5, 0.0, 0.6, 0.8]))
    back = kinematics.quaternion_to_rotation(kinematics.rotation_to_quaternion(half_turn))
    np.testing.assert_allclose(back, half_turn, atol=1e-4)


def test_jacobian_matches_finite_differences():
    q = jnp.asarray(np.deg2rad([10.0, 20.0, -15.0, 30.0, 60.0, -40.0]), jnp.float32)
    jac = np.asarray(kinematics.tip_jacobian(q))
    eps = 1e-3
    p0, r0 = kinematics.tip_pose(q)
    for i in range(6):
        dq = q.at[i].add(eps)
        p1, r1 = kinematics.tip_pose(dq)
        np.testing.assert_allclose((np.asarray(p1) - np.asarray(p0)) / eps, jac[:3, i], atol=2e-3)
        omega = np.asarray(kinematics.rotation_error_vector(r0, r1)) / eps
        np.testing.assert_allclose(omega, jac[3:, i], atol=2e-3)


def test_aligned_pose_near_issue_reference():
    # The issue's reference: the aligned pose over the default hole is near q = (0, 16.9, -13.9, 0, 87, 0)°.
    pos, rot = kinematics.tip_pose(jnp.asarray(np.deg2rad([0, 16.9, -13.9, 0, 87, 0]), jnp.float32))
    assert np.linalg.norm(np.asarray(pos) - np.array([0, 1.2, 0.85])) < 0.002
    assert abs(float(rot[2, 2]) - 1.0) < 1e-3  # z axis of M points up: shaft points down
