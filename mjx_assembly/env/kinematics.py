"""Forward kinematics of the Kawasaki BA006N from the paper's MDH table, in JAX.

Eq 6 gives the modified-DH link transform Rot_x(α_{i-1}) Trans_x(a_{i-1}) Rot_z(θ_i) Trans_z(d_i);
Eq 7 chains the six of them; Table 1 lists (α, a, θ offset, d). The shaft's contact-surface frame M
(Eq 31) sits ``TIP_OFFSET`` beyond the flange along joint 6's axis and is flipped about x, so that
its z axis points back along the shaft: an aligned shaft has R_M = R_G.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

# Table 1: (α_{i-1}, a_{i-1}, θ offset, d_i) per link, m and rad.
MDH_TABLE = np.array(
    [
        [0.0, 0.0, np.pi / 2, 0.43],
        [-np.pi / 2, 0.165, -np.pi / 2, 0.0],
        [0.0, 0.55, 0.0, 0.0],
        [-np.pi / 2, 0.21, 0.0, 0.865],
        [np.pi / 2, 0.0, 0.0, 0.0],
        [-np.pi / 2, 0.0, 0.0, 0.115],
    ]
)

TIP_OFFSET = 0.155
"""Flange to shaft contact surface, m: 25 mm force/torque sensor + 130 mm shaft. With it the tip
sits at P_M = (0, 1.3, 1.19) at θ = 0, as Eq 31 states."""

# Frame M = frame 6 turned π about x (its y and z flip).
_FLIP_X = np.diag([1.0, -1.0, -1.0])


def mdh_transform(alpha, a, theta, d) -> jax.Array:
    """Eq 6: homogeneous transform from frame i-1 to frame i."""
    ca, sa = jnp.cos(alpha), jnp.sin(alpha)
    ct, st = jnp.cos(theta), jnp.sin(theta)
    zero, one = jnp.zeros_like(ct), jnp.ones_like(ct)
    return jnp.stack(
        [
            jnp.stack([ct, -st, zero, a * one]),
            jnp.stack([st * ca, ct * ca, -sa * one, -d * sa * one]),
            jnp.stack([st * sa, ct * sa, ca * one, d * ca * one]),
            jnp.stack([zero, zero, zero, one]),
        ]
    )


def flange_transform(qpos: jax.Array) -> jax.Array:
    """Eq 7: F(θ) = T_0^1 ... T_5^6, the flange frame in the base frame (4x4)."""
    transform = jnp.eye(4, dtype=qpos.dtype)
    for i in range(6):
        alpha, a, offset, d = MDH_TABLE[i]
        transform = transform @ mdh_transform(alpha, a, qpos[i] + offset, d).astype(qpos.dtype)
    return transform


def tip_pose(qpos: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Pose of the shaft contact-surface frame M: (P_M [3], R_M [3, 3])."""
    flange = flange_transform(qpos)
    rot6 = flange[:3, :3]
    pos = flange[:3, 3] + TIP_OFFSET * rot6[:, 2]
    return pos, rot6 @ jnp.asarray(_FLIP_X, qpos.dtype)


def rotation_to_quaternion(rot: jax.Array) -> jax.Array:
    """Unit quaternion (w, x, y, z) of a rotation matrix, with w >= 0.

    Eq 12-13 take square roots of 1 ± trace terms, which lose all precision near 180° turns, so this
    uses the branch-free form with copysign (the same quantities as Eq 13, clipped at 0) and picks
    the hemisphere w >= 0 so that a state never flips sign between steps unless it crosses 180°.
    """
    m00, m11, m22 = rot[0, 0], rot[1, 1], rot[2, 2]
    w = 0.5 * jnp.sqrt(jnp.maximum(0.0, 1.0 + m00 + m11 + m22))
    x = 0.5 * jnp.sqrt(jnp.maximum(0.0, 1.0 + m00 - m11 - m22))
    y = 0.5 * jnp.sqrt(jnp.maximum(0.0, 1.0 - m00 + m11 - m22))
    z = 0.5 * jnp.sqrt(jnp.maximum(0.0, 1.0 - m00 - m11 + m22))
    # Signs relative to w (Eq 13's sign terms); when w is tiny use the largest component instead.
    x = jnp.copysign(x, rot[2, 1] - rot[1, 2])
    y = jnp.copysign(y, rot[0, 2] - rot[2, 0])
    z = jnp.copysign(z, rot[1, 0] - rot[0, 1])
    quat = jnp.stack([w, x, y, z])
    # Near w = 0 the copysign references vanish; fall back to a well-conditioned column.
    near_half_turn = w < 1e-3
    alt = _quaternion_from_largest_axis(rot)
    quat = jnp.where(near_half_turn, alt, quat)
    return quat / jnp.linalg.norm(quat)


def _quaternion_from_largest_axis(rot: jax.Array) -> jax.Array:
    diag = jnp.stack([rot[0, 0], rot[1, 1], rot[2, 2]])
    i = jnp.argmax(diag)
    # Shepperd's method, one branch per dominant axis; jnp.select keeps it jit-able.
    def branch(k):
        j, l = (k + 1) % 3, (k + 2) % 3
        s = jnp.sqrt(jnp.maximum(1e-12, 1.0 + rot[k, k] - rot[j, j] - rot[l, l])) * 2.0
        vec = [None, None, None]
        vec[k] = 0.25 * s
        vec[j] = (rot[j, k] + rot[k, j]) / s
        vec[l] = (rot[l, k] + rot[k, l]) / s
        w = (rot[l, j] - rot[j, l]) / s
        return jnp.stack([w, vec[0], vec[1], vec[2]])
    candidates = jnp.stack([branch(0), branch(1), branch(2)])
    quat = candidates[i]
    return quat * jnp.where(quat[0] < 0, -1.0, 1.0)


def quaternion_to_rotation(quat: jax.Array) -> jax.Array:
    w, x, y, z = quat / jnp.linalg.norm(quat)
    return jnp.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion_multiply(q1: jax.Array, q2: jax.Array) -> jax.Array:
    w1, x1, y1, z1 = q1
    w2, x2, y2, z2 = q2
    return jnp.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def axis_angle_quaternion(axis, angle) -> jax.Array:
    axis = jnp.asarray(axis, dtype=jnp.float32)
    half = 0.5 * angle
    return jnp.concatenate([jnp.cos(half)[None], jnp.sin(half) * axis])


def swing_quaternion(quat: jax.Array) -> jax.Array:
    """The shortest rotation that takes the world z axis to the z axis of ``quat`` ([w, x, y, z]):
    ``quat`` without its twist about its own z axis. Undefined only for an axis pointing straight
    down, which no hole pose reaches."""
    n = quaternion_to_rotation(quat)[:, 2]
    # [1 + e_z·n, e_z × n] = 2 cos(θ/2) [cos(θ/2), sin(θ/2) u] for the rotation by θ about u.
    swing = jnp.stack([1.0 + n[2], -n[1], n[0], jnp.zeros_like(n[0])])
    return swing / jnp.linalg.norm(swing)


def rotation_angle(rot: jax.Array) -> jax.Array:
    """Angle of a rotation matrix, rad, as atan2(sin, cos): arccos of the trace resolves nothing
    below ~0.05° in float32, a fifth of the bore's tilt tolerance."""
    skew = jnp.stack([rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1]])
    return jnp.arctan2(0.5 * jnp.linalg.norm(skew), 0.5 * (jnp.trace(rot) - 1.0))


def rotation_vector_matrix(omega: jax.Array) -> jax.Array:
    """exp([ω]): the rotation by |ω| about ω (the inverse of ``rotation_error_vector``'s log)."""
    angle = jnp.linalg.norm(omega)
    axis = omega / jnp.maximum(angle, 1e-12)
    return quaternion_to_rotation(axis_angle_quaternion(axis, angle))


def rotation_error_vector(rot_current: jax.Array, rot_target: jax.Array) -> jax.Array:
    """World-frame rotation vector ω with exp([ω]) R_current = R_target (the log map)."""
    delta = rot_target @ rot_current.T
    cos_angle = jnp.clip(0.5 * (jnp.trace(delta) - 1.0), -1.0, 1.0)
    angle = jnp.arccos(cos_angle)
    skew = jnp.stack([delta[2, 1] - delta[1, 2], delta[0, 2] - delta[2, 0], delta[1, 0] - delta[0, 1]])
    sin_angle = jnp.sin(angle)
    # angle/(2 sin angle) -> 1/2 as angle -> 0; the error vectors the expert sees never approach π.
    scale = jnp.where(sin_angle > 1e-6, angle / (2.0 * jnp.maximum(sin_angle, 1e-6)), 0.5)
    return scale * skew


def tip_jacobian(qpos: jax.Array) -> jax.Array:
    """Geometric 6x6 Jacobian of frame M: rows 0-2 linear velocity, rows 3-5 angular velocity."""
    def position(q):
        return tip_pose(q)[0]

    linear = jax.jacfwd(position)(qpos)
    # Angular part: column i is joint i's axis in the base frame (all joints are revolute about z_i).
    axes = []
    transform = jnp.eye(4, dtype=qpos.dtype)
    for i in range(6):
        alpha, a, offset, d = MDH_TABLE[i]
        transform = transform @ mdh_transform(alpha, a, qpos[i] + offset, d).astype(qpos.dtype)
        axes.append(transform[:3, 2])
    angular = jnp.stack(axes, axis=1)
    return jnp.concatenate([linear, angular], axis=0)


def inverse_kinematics(target_pos: jax.Array, target_rot: jax.Array, q_seed: jax.Array,
                       iterations: int = 16, max_step: float = 0.5, damping: float = 1e-4,
                       bounds: jax.Array | None = None) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Joint angles that put frame M at (``target_pos``, ``target_rot``): Newton steps on the tip
    Jacobian from ``q_seed``, a fixed number of them so that it traces into one jit-able loop.

    Damped least squares (``damping`` in m², rad²): the paper's start pose θ = 0 is a wrist
    singularity (the Jacobian's smallest singular value is 0 there), where a plain Newton step is
    undefined. Each step is shrunk to at most ``max_step`` rad per joint (a full step from far away
    can flip the wrist), and clipped to ``bounds`` ([6, 2] joint range) if given. Returns (q, position
    residual in m, rotation residual in rad): callers decide what converged means.
    """
    target_pos = jnp.asarray(target_pos, jnp.float32)
    target_rot = jnp.asarray(target_rot, jnp.float32)

    def error(q):
        pos, rot = tip_pose(q)
        return jnp.concatenate([target_pos - pos, rotation_error_vector(rot, target_rot)])

    def newton(q, _):
        jac = tip_jacobian(q)
        dq = jnp.linalg.solve(jac.T @ jac + damping * jnp.eye(6, dtype=q.dtype), jac.T @ error(q))
        q = q + dq * jnp.minimum(1.0, max_step / (jnp.max(jnp.abs(dq)) + 1e-12))
        if bounds is not None:
            q = jnp.clip(q, bounds[:, 0], bounds[:, 1])
        return q, None

    q, _ = jax.lax.scan(newton, jnp.asarray(q_seed, jnp.float32), None, length=iterations)
    err = error(q)
    return q, jnp.linalg.norm(err[:3]), jnp.linalg.norm(err[3:])
