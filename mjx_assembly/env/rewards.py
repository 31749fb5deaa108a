"""Task geometry and the reward terms of Eq 21-30, as pure functions of one env's poses.

All distances are measured in the hole frame G, so "vertical" means along the hole axis also when
the hole is tilted (Sec 5.3, experiments 3-4); for the paper's untilted hole this is the world z of
Eq 24-27.

Every term that is summed into the reward is returned under its paper name; the reward is exactly
their sum. Terms are signed contributions: ``R_theta`` is the *negative* of Eq 23's penalty.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from mjx_assembly.env import kinematics, scene
from mjx_assembly.env.config import EnvConfig

# How far below the entrance plane the tip may be while outside the bore before we call it "went
# around the fixture" (left the workspace). The walls make this unreachable without penetration.
_BELOW_PLANE_MARGIN = 0.005


class Geometry(NamedTuple):
    """Pose relations between the shaft tip M and the hole entrance G for one env."""

    tip_in_hole: jax.Array      # [3] P_M in frame G
    lateral: jax.Array          # L_s of Eq 24: distance from the hole axis
    vertical: jax.Array         # p_M^z - p_G^z in frame G; > 0 above the entrance
    depth: jax.Array            # h_s: insertion depth, max(0, -vertical)
    distance: jax.Array         # |P_M - P_G|
    quat_tip: jax.Array         # q_M [4], w >= 0
    quat_hole: jax.Array        # q_G [4], w >= 0
    quat_alignment: jax.Array   # |q_M . q_G| (Eq 29), or its symmetry-aware counterpart
    orientation_error: jax.Array  # Δβ: rotation angle between M and G (modulo symmetry if enabled)


def geometry(tip_pos: jax.Array, tip_rot: jax.Array, hole_pos: jax.Array, hole_rot: jax.Array,
             config: EnvConfig) -> Geometry:
    rel = hole_rot.T @ (tip_pos - hole_pos)
    lateral = jnp.sqrt(rel[0] ** 2 + rel[1] ** 2 + 1e-18)
    vertical = rel[2]
    q_tip = kinematics.rotation_to_quaternion(tip_rot)
    q_hole = kinematics.rotation_to_quaternion(hole_rot)
    full_dot = jnp.clip(jnp.abs(jnp.dot(q_tip, q_hole)), 0.0, 1.0)
    if config.symmetric_orientation:
        error = _symmetric_orientation_error(hole_rot.T @ tip_rot, config.task)
        alignment = jnp.cos(error / 2)
    else:
        # The angle of R_G^T R_M, not 2·arccos(|q_M·q_G|): the same angle, but arccos near 1 has
        # a float32 noise floor that the orientation shaping would pay out as reward.
        error = kinematics.rotation_angle(hole_rot.T @ tip_rot)
        alignment = full_dot
    return Geometry(
        tip_in_hole=rel,
        lateral=lateral,
        vertical=vertical,
        depth=jnp.maximum(-vertical, 0.0),
        distance=jnp.linalg.norm(tip_pos - hole_pos),
        quat_tip=q_tip,
        quat_hole=q_hole,
        quat_alignment=alignment,
        orientation_error=error,
    )


def _symmetric_orientation_error(rel_rot: jax.Array, task: str) -> jax.Array:
    """Smallest rotation angle from M to any pose the hole cannot tell apart from G."""
    axis_cos = jnp.clip(rel_rot[2, 2], -1.0, 1.0)
    if task == "round":
        return jnp.arccos(axis_cos)  # only the axis matters for a round shaft
    angles = []
    for k in range(4):
        c, s = math.cos(k * math.pi / 2), math.sin(k * math.pi / 2)
        yaw = jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], dtype=rel_rot.dtype)
        cos_angle = jnp.clip(0.5 * (jnp.trace(rel_rot @ yaw) - 1.0), -1.0, 1.0)
        angles.append(jnp.arccos(cos_angle))
    return jnp.min(jnp.stack(angles))


def success_reward(config: EnvConfig) -> float:
    """r_vc, plus (with ``success_value_bonus``) the value of the largest per-step shaping reward."""
    if not config.success_value_bonus:
        return config.success_reward
    max_per_step = config.step_reward_weight * (1.0 + math.e + math.pi)   # max R_1 + max R_2
    return config.success_reward + max_per_step * config.gamma / (1.0 - config.gamma)


def is_success(geo: Geometry, config: EnvConfig) -> jax.Array:
    """Eq 21's condition: Δl <= l, Δβ <= β and h_s >= h."""
    return ((geo.lateral <= config.position_tolerance)
            & (geo.orientation_error <= config.angle_tolerance)
            & (geo.depth >= config.success_depth))


def left_workspace(geo: Geometry, config: EnvConfig) -> jax.Array:
    outside_bore = geo.lateral > config.hole_width / 2
    below_plane = geo.vertical < -_BELOW_PLANE_MARGIN
    return (geo.distance > config.workspace_radius) | (outside_bore & below_plane)


def in_virtual_space(geo: Geometry, config: EnvConfig) -> jax.Array:
    """The sphere of radius VS = σφ around the entrance (Sec 3.5.2), plus the bore itself.

    The paper pays R_2 "after entering the virtual space until assembly completion"; with a 100 mm
    deep hole and VS ≈ 52 mm a shaft deep in the bore lies outside the sphere, so the bore counts
    as inside.
    """
    in_sphere = geo.distance <= config.virtual_space_radius
    in_bore = (geo.vertical < 0.0) & (geo.lateral <= config.hole_width / 2)
    return in_sphere | in_bore


def potential_parts(geo: Geometry, config: EnvConfig) -> tuple[jax.Array, jax.Array]:
    """The position and orientation parts of :func:`potential`."""
    vs = config.virtual_space_radius
    if config.shaping_lateral_scale > 0:
        axial = jnp.abs(geo.vertical + config.shaping_target_depth)
        phi_pos = -jnp.log1p(geo.lateral / config.shaping_lateral_scale) - axial / vs
    elif config.shaping_target_depth == 0.0:
        phi_pos = -geo.distance / vs
    else:
        goal = jnp.array([0.0, 0.0, -config.shaping_target_depth], geo.tip_in_hole.dtype)
        phi_pos = -jnp.linalg.norm(geo.tip_in_hole - goal) / vs
    error = geo.orientation_error
    if config.shaping_angle_scale > 0:
        error = jnp.log1p(error / config.shaping_angle_scale)
    phi_rot = -config.shaping_orientation * error
    return phi_pos, phi_rot


def potential(geo: Geometry, config: EnvConfig) -> jax.Array:
    """Φ(s) = −|P_M − P_target| / VS − w_β Δβ for potential-based shaping, P_target the entrance
    P_G or, with ``shaping_target_depth``, the point that far down the hole axis, and w_β =
    ``shaping_orientation`` per rad of orientation error; ``shaping_lateral_scale`` and
    ``shaping_angle_scale`` make the distance from the axis and Δβ pay on a log scale."""
    phi_pos, phi_rot = potential_parts(geo, config)
    return phi_pos + phi_rot if config.shaping_orientation > 0 else phi_pos


def local_shaping(geo: Geometry, prev_geo: Geometry, config: EnvConfig) -> jax.Array:
    """[2]: the shaping term of :func:`reward_terms` split between the agents, position part
    (agent 1) and orientation part (agent 2); their sum is the global term."""
    now, before = potential_parts(geo, config), potential_parts(prev_geo, config)
    return config.shaping_potential * (config.gamma * jnp.stack(now) - jnp.stack(before))


def reward_terms(
    geo: Geometry,
    joint_step: jax.Array,
    success: jax.Array,
    collision: jax.Array,
    left: jax.Array,
    prev_potential: jax.Array,
    config: EnvConfig,
) -> tuple[dict[str, jax.Array], dict[str, jax.Array]]:
    """The per-step reward terms (summed into the global reward) and the parts of R_1.

    ``joint_step`` are the six commanded joint increments of this step in rad (Eq 23's θ_i).
    """
    f32 = jnp.float32
    vs = config.virtual_space_radius
    inside = in_virtual_space(geo, config)
    r_l = 1.0 - geo.lateral / vs                                       # Eq 24
    r_z = config.lambda_z * (1.0 - jnp.abs(geo.vertical) / vs)         # Eq 25
    if config.insertion_reward == "paper":
        r_in = jnp.exp(1.0 - geo.depth / config.success_depth)         # Eq 26 as printed
    else:
        r_in = jnp.exp(geo.depth / config.success_depth)
    r_1 = r_l + jnp.where(geo.vertical >= 0.0, r_z, r_in)              # Eq 27
    r_2 = math.pi - jnp.arccos(geo.quat_alignment)                     # Eq 29
    shaping = config.shaping_potential * (config.gamma * potential(geo, config) - prev_potential)
    terms = {
        "R_g": jnp.where(success, success_reward(config), 0.0),        # Eq 21
        "R_F": jnp.where(collision, config.collision_penalty, 0.0),     # Eq 22
        "R_workspace": jnp.where(left & ~collision, config.collision_penalty, 0.0),
        "R_theta": -jnp.log(jnp.sum(jnp.abs(joint_step)) + 1.0),       # Eq 23, as a penalty
        "R_1": jnp.where(inside, config.step_reward_weight * r_1, 0.0),
        "R_2": jnp.where(inside, config.step_reward_weight * r_2, 0.0),
        "shaping": jnp.where(config.shaping_potential > 0, shaping, 0.0),
    }
    parts = {
        "r_L": jnp.where(inside, r_l, 0.0),
        "r_z": jnp.where(inside & (geo.vertical >= 0.0), r_z, 0.0),
        "r_in": jnp.where(inside & (geo.vertical < 0.0), r_in, 0.0),
        "in_virtual_space": inside,
    }
    cast = lambda d: {k: jnp.asarray(v, f32) for k, v in d.items()}
    return cast(terms), cast(parts)


# Points on the round shaft's rim tested against the bore: a 128-gon lies within r(1 - cos(π/128))
# = 6 µm of the 40 mm circle, 1.5% of the 0.4 mm gap.
_ROUND_RIM_POINTS = 128


def _shaft_outline(config: EnvConfig) -> jax.Array:
    """The shaft's cross-section outline in frame M (z = 0 plane), [K, 3]."""
    half = config.shaft_size / 2
    if config.task == "square":
        xy = [[half, half], [half, -half], [-half, half], [-half, -half]]
    else:
        angles = [2 * math.pi * k / _ROUND_RIM_POINTS for k in range(_ROUND_RIM_POINTS)]
        xy = [[half * math.cos(a), half * math.sin(a)] for a in angles]
    return jnp.asarray([[x, y, 0.0] for x, y in xy], jnp.float32)


def wall_contact(geo: Geometry, tip_rot: jax.Array, hole_rot: jax.Array, config: EnvConfig) -> jax.Array:
    """Rigid-geometry contact test of the kinematic backend: does the shaft overlap the hole body?

    The shaft's part inside the straight bore is the convex hull of its tip-face outline and of
    where its edges cross the top of the straight wall; the bore is convex, so the shaft is clear
    iff those points are.
    A point below the plane touches if it lies in the wall material around the bore, or below the
    bottom. Tested against MuJoCo's own shaft-hole distance in tests/test_scene.py.
    """
    rel_rot = hole_rot.T @ tip_rot
    tip_face = geo.tip_in_hole + _shaft_outline(config) @ rel_rot.T          # [K, 3], frame G
    axis = rel_rot[:, 2]                                                     # back along the shaft
    gap_half = config.hole_width / 2
    if config.task == "square":
        rim_depth, wall = 0.0, scene.WALL_THICKNESS      # box walls: a sharp rim at the entrance
    else:
        # The capsule ring's rim is rounded: its caps (radius r, tops flush with the entrance)
        # open the bore to gap_half + r at the plane; the straight wall starts r below it.
        r = scene.ROUND_RING_RADIUS
        rim_depth, wall = r, 2 * r
    # Where each edge, followed back up the shaft, crosses the top of the straight wall.
    rise = jnp.maximum(axis[2], 1e-3)
    at_rim = tip_face + jnp.maximum(-rim_depth - tip_face[:, 2:3], 0.0) / rise * axis
    points = jnp.concatenate([tip_face, at_rim])
    below = jnp.concatenate([tip_face[:, 2], tip_face[:, 2]]) < 0.0
    if config.task == "square":
        extent = jnp.max(jnp.abs(points[:, :2]), axis=1)
        gap = jnp.full(points.shape[0], gap_half)
    else:
        extent = jnp.sqrt(jnp.sum(points[:, :2] ** 2, axis=1))
        above_wall = jnp.clip(points[:, 2] + rim_depth, 0.0, rim_depth)   # height into the cap
        gap = gap_half + rim_depth - jnp.sqrt(jnp.maximum(rim_depth**2 - above_wall**2, 0.0))
    in_fixture = extent < gap_half + wall
    in_wall = (extent > gap) | (points[:, 2] < -config.hole_depth)
    return jnp.any(below & in_fixture & in_wall)


def collision_detected(ft_now: jax.Array, ft_prev: jax.Array, config: EnvConfig) -> jax.Array:
    """Sec 5.1.2: any axis of the force or moment changing faster than F_max / M_max over the step."""
    rate = jnp.abs(ft_now - ft_prev) / config.control_dt
    return jnp.any(rate[:3] > config.force_rate_limit) | jnp.any(rate[3:] > config.torque_rate_limit)
