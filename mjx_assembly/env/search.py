"""A force-guided search: the scripted expert's approach, then a guarded descent that feels for the
hole with the wrist F/T sensor, the classical baseline of a real cell whose hole pose is uncertain.

Above the hole it is the expert (``mjx_assembly.env.expert``): line up on the observed axis at the
stand-off, descend. From ``slow_height`` above the observed entrance it descends at
``touch_speed``, slow enough that landing on the hole's top face stays inside the collision test
(50 N/s over a 0.1 s step is 5 N; the servos and the contact together are ~5e4 N/m, so ~0.1 mm of
interference per step). On the top face (an axial push while the shaft is still at the entrance)
it pecks: the moment of that push says on which side of the shaft the face is, and the next step
lifts the shaft clear and moves it ``peck_step`` away from that side, all within one step, so the
step ends without contact and no sliding friction is ever released. Inside the bore it descends at
``bore_speed``, yielding sideways to a lateral push and turning about the tip to a moment, and backs
off when a force or moment rate nears the limit. With ``follow_wall`` (admittance mode) it also
leans the shaft towards a tilted bore's wall as that wall pushes the compliant tip aside.

It reads only what a cell has: the servo targets, the joint angles, the observed hole pose, the
F/T reading (noise included) and, with ``follow_wall``, the admittance loop's own offset; never
the physical hole. It keeps no memory: every phase follows
from the pose and the reading, so it is a ``policy(state) -> action`` like the expert, and serves
as a demonstrator as well.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp

from mjx_assembly.configs import ConfigError, check_numbers
from mjx_assembly.env import kinematics
from mjx_assembly.env.assembly import AssemblyEnv, State, full_float32
from mjx_assembly.env.expert import ExpertConfig, make_expert


@dataclasses.dataclass(frozen=True)
class SearchConfig:
    """Speeds and thresholds of the force-guided search (None: chosen from the env's servo mode)."""

    slow_height: float = 0.0008
    """Height above the observed entrance, m, from which the descent slows to ``touch_speed``."""

    touch_speed: float | None = None
    """Descent per step near the entrance, m. None: 0.05 mm with the position servos (landing
    measured at 28 N/s, 0.29 N·m/s), 0.2 mm with ``admittance`` (~2 N through its damper)."""

    bore_speed: float = 0.002
    """Descent per step once the shaft is in the bore, m. With the stiff servos no useful speed
    follows a tilted bore's wall inside the collision test (at 1 mm per step a wall met at 2° of
    tilt loaded the tip by 8.5 N within one step, measured); 2 mm keeps a parallel bore quick."""

    slow_bore_depth: float | None = None
    """Depth below the observed entrance, m, from which the bore descent slows to
    ``slow_bore_speed`` (None: never). A tilted bore's wall can first be met only below
    clearance / tan(tilt), and the first touch's moment grows with the descent speed and the
    friction (``EnvConfig.contact_friction``), not with the tilt (``benchmarks/tilt_probe.py``)."""

    slow_bore_speed: float = 0.00004
    """Descent per step below ``slow_bore_depth``, m."""

    touch_force: float = 0.5
    """Contact force, N, that counts as touching (raised to 4 sigma of the sensor noise)."""

    bore_depth: float = 0.0015
    """Depth below the observed entrance, m, beyond which the shaft counts as in the bore."""

    peck_lift: float = 0.0003
    """Lift per peck, m: enough to leave the face within the step (~0.06 mm of interference)."""

    peck_step: float = 0.0003
    """Sideways move per peck, m: under the 0.8 mm window of the square's free play, so it cannot
    step over the hole."""

    search_radius: float = 0.004
    """Largest sideways distance from the observed axis the search goes, m."""

    lateral_compliance: float = 1e-5
    """Sideways yield per newton of lateral push in the bore, m/N (the arm gives ~2e-5 m/N)."""

    rotational_compliance: float = 0.02
    """Turn per N·m of moment about the tip in the bore, rad (capped at ``max_turn``)."""

    max_turn: float = math.radians(0.1)
    """Largest turn per step in the bore, rad."""

    back_off: float = 0.6
    """Share of the collision test's force or moment rate at which the descent reverses."""

    follow_wall: float = 0.0
    """Gain of the tilt follower in the bore (0: off; needs ``EnvConfig.admittance``). A tilted
    bore's wall pushes the tip aside as the shaft descends, and the admittance yields to it by an
    offset of a few micrometres. Each step the shaft turns about the point where its axis
    crosses the observed entrance so that the target tip moves this share of that offset: the
    axis leans towards the bore's (the turn capped at ``max_turn``). With ``slow_bore_depth``
    it is the search that copes with an angular error (``benchmarks/RESULTS.md``, session 24)."""

    follow_depth: float = 0.0
    """Depth below the observed entrance, m, from which the tilt follower acts. The follower
    cannot tell a tilted wall's push from what a peck on the top face left in the admittance's
    offset (~0.09 mm, fading at the admittance's K / D, 0.05 per second by default, against the
    ~5 µm a followed wall holds); following that residue leans the shaft into the bore's wall.
    A centred shaft meets a wall tilted by up to 1° no higher than 23 mm down."""

    def __post_init__(self):
        check_numbers(self)
        for name in ("follow_wall", "follow_depth"):
            if getattr(self, name) < 0:
                raise ConfigError(f"SearchConfig.{name} must be >= 0, got {getattr(self, name)}")


def make_search(env: AssemblyEnv, config: SearchConfig | None = None,
                expert_config: ExpertConfig | None = None):
    """Returns ``policy(state) -> action`` (unbatched; vmap it)."""
    cfg = config or SearchConfig()
    c = env.config
    if cfg.follow_wall > 0 and not c.admittance:
        raise ConfigError("SearchConfig.follow_wall reads the admittance's offset: it needs "
                         "EnvConfig.admittance")
    touch = cfg.touch_speed or (0.0002 if c.admittance else 0.00005)
    bore = cfg.bore_speed
    touch_force = max(cfg.touch_force, 4.0 * c.ft_noise_force)
    expert_cfg = expert_config or ExpertConfig()
    depth_goal = c.success_depth + expert_cfg.overshoot
    expert = make_expert(env, expert_cfg)
    lever = kinematics.TIP_OFFSET  # sensor site to tip, along the shaft
    rate_limit = jnp.asarray([c.force_rate_limit] * 3 + [c.torque_rate_limit] * 3, jnp.float32)

    @full_float32
    def policy(state: State) -> jax.Array:
        hole_pos, hole_rot = env.control_hole(state)
        q_ref = state.info["target"]
        ref_pos, ref_rot = kinematics.tip_pose(q_ref)
        rel = hole_rot.T @ (ref_pos - hole_pos)
        axis = hole_rot.T @ ref_rot[:, 2]  # the shaft's (target) axis in the observed hole frame
        tip_pos, tip_rot = kinematics.tip_pose(env.joint_angles(state))
        rel_tip = hole_rot.T @ (tip_pos - hole_pos)
        reading, rate = env.wrench_reading(state)
        # The reading is what the shaft exerts, in the sensor (= shaft) frame; turn it into the
        # push on the shaft in the observed hole frame.
        to_hole = hole_rot.T @ tip_rot
        push = -(to_hole @ reading[:3])
        moment = -(to_hole @ reading[3:])
        lateral_push = jnp.linalg.norm(push[:2])
        angle_err = jnp.linalg.norm(kinematics.rotation_error_vector(ref_rot, hole_rot))

        near = (rel[2] < 0.02 + 1e-3) & (jnp.linalg.norm(rel[:2]) < cfg.search_radius) & (
            angle_err < math.radians(3.0))
        entering = rel[2] < cfg.slow_height + 0.005
        in_bore = rel_tip[2] < -cfg.bore_depth
        touching = jnp.linalg.norm(push) > touch_force
        on_face = touching & ~in_bore & (push[2] > lateral_push)
        rates_high = jnp.any(jnp.abs(rate) > cfg.back_off * rate_limit)

        # Free descent: fast down to the slow zone, then feel for the face.
        dz_free = -jnp.clip(rel[2] - cfg.slow_height, touch, 0.005)
        speed = bore if cfg.slow_bore_depth is None else jnp.where(
            rel_tip[2] < -cfg.slow_bore_depth, cfg.slow_bore_speed, bore)
        dz = jnp.where(in_bore, -jnp.minimum(speed, rel[2] + depth_goal), dz_free)
        # Peck: the moment of the face's push puts it at (x, y) = (-(M_y + L F_x), M_x - L F_y) / F_z
        # from the shaft's axis; the hole lies the other way.
        face_at = jnp.stack([-(moment[1] + lever * push[0]), moment[0] - lever * push[1]]) / jnp.maximum(
            push[2], 1e-6)
        away = -face_at / jnp.maximum(jnp.linalg.norm(face_at), 1e-9)
        lateral = jnp.where(on_face, cfg.peck_step * away, 0.0)
        dz = jnp.where(on_face, cfg.peck_lift, dz)
        # In the bore: yield to a sideways push and turn about the tip with the moment there.
        wall = touching & in_bore
        lateral = jnp.where(wall, jnp.clip(cfg.lateral_compliance * push[:2], -bore, bore), lateral)
        moment_tip = moment + jnp.cross(jnp.array([0.0, 0.0, lever]), push)
        turn = cfg.rotational_compliance * moment_tip * jnp.array([1.0, 1.0, 0.0])
        turn = jnp.where(wall, _capped(turn, cfg.max_turn), 0.0)
        if cfg.follow_wall > 0:
            # Turn about the entrance crossing, not the tip: at the tip the wall is already
            # touching, and a turn about it would swing the shaft into the entrance's far side.
            r = axis * (rel[2] / axis[2])  # entrance crossing -> target tip
            # The admittance's own offset: it moves only under a contact wrench, where the
            # encoders' tip against the target also carries the servos' tracking error.
            offset = hole_rot.T @ state.info["compliance"][:3]
            offset = offset - axis * (axis @ offset)
            w = _capped(jnp.cross(r, cfg.follow_wall * offset) / jnp.maximum(r @ r, 1e-6), cfg.max_turn)
            follow = in_bore & (rel_tip[2] < -cfg.follow_depth)
            turn = jnp.where(follow, w, turn)
            lateral = lateral + jnp.where(follow, jnp.cross(w, r)[:2], 0.0)
        # A rate near the limit: stop pushing and back out a little.
        dz = jnp.where(rates_high & ~on_face, touch, dz)
        # Above the bore hold the observed axis' orientation; in it only the bore turns the shaft.
        align = jnp.where(in_bore, 0.0, 1.0) * (hole_rot.T @ kinematics.rotation_error_vector(ref_rot, hole_rot))
        # Descend along the shaft's own axis, which the bore may have turned from the observed one.
        delta = jnp.concatenate([lateral, jnp.zeros(1)]) + dz * jnp.where(in_bore, axis, jnp.array([0.0, 0.0, 1.0]))
        twist = jnp.concatenate([hole_rot @ delta, hole_rot @ (turn + align)])
        searching = near & entering
        return jnp.where(searching, env.action_of_twist(twist, q_ref, hole_pos, hole_rot, damping=expert_cfg.damping),
                         expert(state))

    return policy


def _capped(turn: jax.Array, limit: float) -> jax.Array:
    """``turn`` (a rotation vector) shortened to at most ``limit`` rad, direction kept."""
    return turn * jnp.minimum(1.0, limit / (jnp.linalg.norm(turn) + 1e-12))
