"""A scripted expert: a Cartesian servo on the tip frame through the JAX kinematics.

It proves the task is solvable with the env's own actions (joint increments of at most 3°, or the
tip increments of ``action_space='cartesian'``) and is
the classical-controller baseline. Each step it picks a tip goal (a stand-off point on the hole axis
until position and orientation match, then points down the axis to the success depth), limits the
Cartesian step, and maps it to joint increments with damped least squares on the 6x6 Jacobian.

It plans on the servo *targets* rather than the measured joint angles: the stiff servos settle on
their targets, and the targets are what the action moves.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import jax
import jax.numpy as jnp

from mjx_assembly.env import kinematics
from mjx_assembly.env.assembly import AssemblyEnv, State, full_float32


@dataclasses.dataclass(frozen=True)
class ExpertConfig:
    """Gains and limits of the scripted expert."""

    standoff: float = 0.02
    """Height above the entrance, along the hole axis, where the shaft lines up before descending."""

    approach_step: float = 0.03
    """Largest tip translation per step while approaching, m."""

    insert_step: float = 0.005
    """Largest tip translation per step while inserting, m (50 mm/s)."""

    align_position: float = 0.0002
    """Lateral error below which the descent starts, m."""

    align_angle: float = math.radians(0.2)
    """Orientation error below which the descent starts, rad."""

    overshoot: float = 0.001
    """How far past the success depth the descent aims, m (4 mm above the bottom)."""

    damping: float = 1e-4
    """Damped-least-squares regularisation of the expert's joint steps, in either action space
    (a Cartesian action is chosen so that the env's own ``cartesian_damping`` yields this step)."""

    position_bias: tuple[float, float] = (0.0, 0.0)
    """Deliberate lateral offset (hole frame x, y) of every goal, m: a misaligned expert for tests."""

    angle_bias: float = 0.0
    """Deliberate tilt of the goal orientation about the hole x axis, rad."""


def make_expert(env: AssemblyEnv, config: ExpertConfig | None = None):
    """Returns ``policy(state) -> action`` (unbatched; vmap it)."""
    apply, params = make_expert_apply(env, config)
    return lambda state: apply(params, state)


def make_expert_apply(env: AssemblyEnv, config: ExpertConfig | None = None
                      ) -> tuple[Callable[[dict[str, jax.Array], State], jax.Array], dict[str, jax.Array]]:
    """``(apply(params, state) -> action, params)``: the expert with its deliberate biases
    (``position_bias``, ``angle_bias``) as parameters, so that a compiled rollout of one expert
    serves every bias (``eval.rollout.StatePolicy``); the other fields are fixed."""
    cfg = config or ExpertConfig()
    env_cfg = env.config
    depth_goal = env_cfg.success_depth + cfg.overshoot
    yaw_options = _yaw_options(env_cfg)
    params = {"position_bias": jnp.asarray(cfg.position_bias, jnp.float32),
              "angle_bias": jnp.asarray(cfg.angle_bias, jnp.float32)}

    @full_float32
    def apply(params: dict[str, jax.Array], state: State) -> jax.Array:
        qpos = state.info["target"]
        hole_pos, hole_rot = env.control_hole(state)  # the observed hole, never the physical one
        tip_pos, tip_rot = kinematics.tip_pose(qpos)
        goal_rot = _goal_rotation(hole_rot, tip_rot, yaw_options, params["angle_bias"])
        rel = hole_rot.T @ (tip_pos - hole_pos)
        lateral = jnp.linalg.norm(rel[:2] - params["position_bias"])
        angle_err = jnp.linalg.norm(kinematics.rotation_error_vector(tip_rot, goal_rot))
        aligned = (lateral < cfg.align_position) & (angle_err < cfg.align_angle)
        inside = rel[2] < 0.0
        bias = jnp.concatenate([params["position_bias"], jnp.zeros(1, jnp.float32)])
        standoff_goal = hole_pos + hole_rot @ (bias + jnp.array([0.0, 0.0, cfg.standoff]))
        below_standoff = rel[2] < cfg.standoff - 1e-3
        # Descend once lined up (and keep descending once in the bore); while lined up only in
        # height, slide down the axis from wherever the tip is on it.
        descending = aligned | inside
        depth_target = hole_pos + hole_rot @ (bias + jnp.array([0.0, 0.0, -depth_goal]))
        # Not aligned but already low: correct at the current height, do not climb back.
        hold_height = hole_pos + hole_rot @ (bias + jnp.array([0.0, 0.0, rel[2]]))
        goal_pos = jnp.where(descending, depth_target,
                             jnp.where(below_standoff & (lateral < 0.002), hold_height, standoff_goal))
        step_limit = jnp.where(descending, cfg.insert_step, cfg.approach_step)
        delta_pos = goal_pos - tip_pos
        delta_pos = delta_pos * jnp.minimum(1.0, step_limit / (jnp.linalg.norm(delta_pos) + 1e-12))
        delta_rot = kinematics.rotation_error_vector(tip_rot, goal_rot)
        twist = jnp.concatenate([delta_pos, delta_rot])
        # In either action space: the action that moves the tip along this twist as far as one step
        # allows, direction kept (damped least squares + the 3° joint limit for joint actions).
        return env.action_of_twist(twist, qpos, hole_pos, hole_rot, damping=cfg.damping)

    return apply, params


def _yaw_options(config) -> tuple[float, ...]:
    # With the symmetry-aware success test any of the square's four yaws is fine; the paper's test
    # demands the hole's own orientation.
    if config.symmetric_orientation and config.task == "square":
        return (0.0, math.pi / 2, math.pi, -math.pi / 2)
    return (0.0,)


def _goal_rotation(hole_rot, tip_rot, yaw_options, angle_bias):
    tilt = kinematics.quaternion_to_rotation(
        kinematics.axis_angle_quaternion([1.0, 0.0, 0.0], jnp.asarray(angle_bias, jnp.float32)))
    candidates = []
    for yaw in yaw_options:
        c, s = math.cos(yaw), math.sin(yaw)
        rz = jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        candidates.append(hole_rot @ tilt @ rz)
    if len(candidates) == 1:
        return candidates[0]
    errors = jnp.stack([jnp.linalg.norm(kinematics.rotation_error_vector(tip_rot, r)) for r in candidates])
    return jnp.stack(candidates)[jnp.argmin(errors)]
