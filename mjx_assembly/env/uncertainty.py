"""Per-episode uncertainty: where the hole really is, what the F/T sensor reports, how the arm and
the contacts behave.

Pure functions of a PRNG key and the :class:`EnvConfig`; the env draws them at reset and keeps the
result in ``State.info``. A pose error is six numbers in the observed hole frame G: the entrance's
offset (x, y lateral, z axial, m), the tilt of the axis as a rotation vector in G's xy plane (rad)
and a yaw about the axis (rad). The physical hole is the observed one moved by it; nothing the
policy or a scripted controller reads is moved.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from mjx_assembly.env import kinematics
from mjx_assembly.env.config import EnvConfig

POSE_ERROR_FIELDS = ("hole_lateral_error", "hole_axial_error", "hole_tilt_error", "hole_yaw_error")
"""The magnitudes of a pose error, in the order of :func:`pose_error_magnitudes`."""


def pose_error_magnitudes(config: EnvConfig) -> np.ndarray:
    """(lateral m, axial m, tilt rad, yaw rad): the configured size of the hole pose error."""
    return np.array([getattr(config, f) for f in POSE_ERROR_FIELDS], np.float32)


def curriculum_error_scale(difficulty: jax.Array, config: EnvConfig) -> jax.Array:
    """The share of the pose error magnitudes a curriculum start draws at ``difficulty``
    (``curriculum_pose_error``; 1 without it)."""
    if config.curriculum_pose_error <= 0:
        return jnp.ones_like(jnp.asarray(difficulty, jnp.float32))
    lo, hi = config.curriculum_pose_error_from, config.curriculum_pose_error
    return jnp.clip((jnp.asarray(difficulty, jnp.float32) - lo) / (hi - lo), 0.0, 1.0)


def draw_pose_error(key: jax.Array, magnitudes: jax.Array, distribution: str) -> jax.Array:
    """One pose error ``[dx, dy, dz, tilt_x, tilt_y, yaw]`` (hole frame, m and rad).

    Lateral offset and tilt point in directions drawn uniformly in the entrance plane, axial offset
    and yaw take a random sign; with ``distribution='uniform'`` each magnitude is scaled by U(0, 1).
    """
    k_scale, k_lat, k_tilt, k_sign = jax.random.split(key, 4)
    size = jnp.asarray(magnitudes, jnp.float32)
    if distribution == "uniform":
        size = size * jax.random.uniform(k_scale, (4,))
    lat_dir = jax.random.uniform(k_lat, (), maxval=2 * math.pi)
    tilt_dir = jax.random.uniform(k_tilt, (), maxval=2 * math.pi)
    signs = jnp.where(jax.random.bernoulli(k_sign, 0.5, (2,)), 1.0, -1.0)
    return jnp.stack([size[0] * jnp.cos(lat_dir), size[0] * jnp.sin(lat_dir), signs[0] * size[1],
                      size[2] * jnp.cos(tilt_dir), size[2] * jnp.sin(tilt_dir), signs[1] * size[3]])


def physical_hole(pos: jax.Array, quat: jax.Array, error: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The physical hole (P_G, q_G): the observed pose ``(pos, quat)`` moved by ``error``."""
    rot = kinematics.quaternion_to_rotation(quat)
    tilt = jnp.sqrt(error[3] ** 2 + error[4] ** 2)
    # The tilt axis as a unit vector; any unit vector serves when there is no tilt.
    axis = jnp.where(tilt > 0, jnp.stack([error[3], error[4], 0.0]) / jnp.maximum(tilt, 1e-12),
                     jnp.array([1.0, 0.0, 0.0]))
    q_err = kinematics.quaternion_multiply(kinematics.axis_angle_quaternion(axis, tilt),
                                           kinematics.axis_angle_quaternion([0.0, 0.0, 1.0], error[5]))
    new_quat = kinematics.quaternion_multiply(quat, q_err)
    return pos + rot @ error[:3], new_quat / jnp.linalg.norm(new_quat)


def draw_physics(key: jax.Array, config: EnvConfig) -> dict[str, jax.Array]:
    """Per-episode physics factors in ``State.info``: ``friction_scale`` (scalar) and
    ``servo_gain_scale`` [6], each present only when its range is set."""
    k_fric, k_gain = jax.random.split(key)
    out = {}
    if config.friction_range > 0:
        out["friction_scale"] = 1.0 + config.friction_range * jax.random.uniform(
            k_fric, (), minval=-1.0, maxval=1.0)
    if config.servo_gain_range > 0:
        out["servo_gain_scale"] = 1.0 + config.servo_gain_range * jax.random.uniform(
            k_gain, (6,), minval=-1.0, maxval=1.0)
    return out


def episode_model(model, factors: dict[str, jax.Array], contact_geoms: np.ndarray,
                  actuators: np.ndarray):
    """``model`` (mjx.Model) with one episode's friction and servo stiffness. Inside a vmapped step
    the changed fields are batched per env; every other field stays shared."""
    changes = {}
    if "friction_scale" in factors:
        friction = jnp.asarray(model.geom_friction)
        changes["geom_friction"] = friction.at[contact_geoms, 0].multiply(factors["friction_scale"])
    if "servo_gain_scale" in factors:
        scale = factors["servo_gain_scale"]
        # A position servo is force = kp·ctrl − kp·q (− kv·q̇): both kp entries scale together.
        gain = jnp.asarray(model.actuator_gainprm)
        bias = jnp.asarray(model.actuator_biasprm)
        changes["actuator_gainprm"] = gain.at[actuators, 0].multiply(scale)
        changes["actuator_biasprm"] = bias.at[actuators, 1].multiply(scale)
    return model.replace(**changes) if changes else model


def reading_scale(config: EnvConfig) -> np.ndarray:
    """Per-axis scale of the wrench in the observation: the change the collision test allows in
    one step (F_max·ΔT for forces, M_max·ΔT for moments)."""
    return np.array([config.force_rate_limit * config.control_dt] * 3
                    + [config.torque_rate_limit * config.control_dt] * 3, np.float32)


def noisy_reading(key: jax.Array, wrench: jax.Array, config: EnvConfig) -> jax.Array:
    """The F/T reading the policy sees: ``wrench`` plus white noise of ``ft_noise_force`` /
    ``ft_noise_torque`` per axis."""
    if config.ft_noise_force == 0 and config.ft_noise_torque == 0:
        return wrench
    std = jnp.asarray([config.ft_noise_force] * 3 + [config.ft_noise_torque] * 3, jnp.float32)
    return wrench + std * jax.random.normal(key, (6,))


def readings_depth(config: EnvConfig) -> int:
    """Rows of ``State.info['ft_readings']``: the current reading, the one before (for the rate)
    and ``obs_wrench_history`` earlier ones."""
    return 1 + max(1, config.obs_wrench_history)
