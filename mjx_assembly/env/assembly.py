"""The shaft-hole assembly environment: pure ``reset(key) -> State`` and ``step(State, action) -> State``.

One env step is ΔT = ``control_dt`` of physics (Table 3). The action's six numbers in [-1, 1] are
joint increments of at most ``max_joint_step`` added to the servo targets (Sec 3.5.2); agent 1 owns
joints 1-3 and agent 2 joints 4-6 (Eq 19-20). Within a step the servo target moves linearly from the old to
the new target, so the arm moves smoothly (the paper's controller limits the angle per step for the
same reason, Sec 5.1.2). With ``action_space='cartesian'`` (not in the paper) the six numbers are a
tip translation and rotation in the hole frame instead, turned into joint increments here
(``joint_step_of``), and the same per-joint limit applies.

Finished envs reset themselves inside ``step`` (auto-reset), so a vmapped batch keeps running; the
transition's true next state is kept in ``info["next_obs"]``.
"""

from __future__ import annotations

import functools
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from mjx_assembly._quiet import quiet_mjx_import

with quiet_mjx_import():
    import mujoco
    from mujoco import mjx

from mjx_assembly.env import compliance, kinematics, rewards, scene, uncertainty
from mjx_assembly.env.config import EnvConfig
from mjx_assembly.names import REWARD_PARTS, REWARD_TERMS

# The servo target moves linearly across the whole step, so a constant action is a constant joint
# velocity: ramping faster and holding stopped the arm every step, and those accelerations alone
# changed the raw F/T moment by up to 5 N·m/s.
_RAMP_FRACTION = 1.0

# Owner of an S entry that no agent observes, only the global critic (``obs_privileged_pose``).
_CRITIC_ONLY = -2

# The entries of ``AssemblyEnv._relative_pose``, in its order, 3 numbers each.
_RELATIVE_POSE_FIELDS = ("tip_in_hole", "tip_in_hole_fine", "rotation_error", "rotation_error_fine")

AGENT_ACTION_INDICES = ((0, 1, 2), (3, 4, 5))


def full_float32(fn):
    """Trace ``fn`` with full-float32 matrix products.

    On NVIDIA GPUs XLA's default float32 matmul runs in TF32 (10-bit mantissa). Measured on an H100
    (benchmarks/RESULTS.md, 2026-12-13): with it the scripted expert assembled the round hole in
    0/256 trials at the paper's fixed pose (256/256 with full precision): a 1e-3 relative error on a
    1.3 m arm is a millimetre, against 0.4 mm of clearance. The precision is fixed at trace time, so
    it holds inside any outer jit; the networks keep the default.
    """
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with jax.default_matmul_precision("float32"):
            return fn(*args, **kwargs)
    return wrapper


# XLA's CPU fusion emitters (the default of jaxlib 0.10) compile MJX programs in about 1.4x the time
# of the older emitters and run them 5-25x slower (benchmarks/RESULTS.md, "MJX on a CPU: the older
# fusion emitters"), for the same rewards and observations to 1e-9; so programs with MJX physics on
# a CPU ask for the older ones. The kinematic toy's training chunk ran no faster with them and keeps
# XLA's defaults (and with them its numbers), as does every GPU program.
_MJX_CPU_COMPILER_OPTIONS = {"xla_cpu_use_fusion_emitters": False}


@functools.cache
def _cpu_compiler_options_known() -> bool:
    """Whether this jaxlib takes ``_MJX_CPU_COMPILER_OPTIONS`` (a later one may drop the option)."""
    try:
        jax.jit(lambda x: x + 1, compiler_options=_MJX_CPU_COMPILER_OPTIONS).lower(jnp.zeros(())).compile()
    except Exception:  # noqa: BLE001 - any refusal means: compile with XLA's defaults
        return False
    return True


def compiler_options(backend: str) -> dict[str, Any] | None:
    """The XLA options for a program that steps an env of ``backend`` (``jax.jit(...,
    compiler_options=...)``): the older CPU fusion emitters for MJX on a CPU, else None (XLA's
    defaults)."""
    if backend != "mjx" or jax.default_backend() != "cpu" or not _cpu_compiler_options_known():
        return None
    return dict(_MJX_CPU_COMPILER_OPTIONS)


@struct.dataclass
class KinematicData:
    """Stand-in for ``mjx.Data`` in the kinematic backend: joints sit exactly at their targets."""

    qpos: jax.Array
    qvel: jax.Array
    mocap_pos: jax.Array
    mocap_quat: jax.Array
    sensordata: jax.Array
    time: jax.Array


@struct.dataclass
class State:
    data: Any  # mjx.Data, or KinematicData for the kinematic backend
    obs: jax.Array
    reward: jax.Array
    done: jax.Array
    metrics: dict[str, jax.Array]
    info: dict[str, Any]


class AssemblyEnv:
    """BA006N shaft-hole assembly; see :class:`mjx_assembly.env.config.EnvConfig` for every setting."""

    def __init__(self, config: EnvConfig):
        self.config = config
        self.mj_model = scene.build_model(config)
        m = self.mj_model
        # Names are resolved once here; step only indexes arrays.
        self._qpos_adr = np.array([m.jnt_qposadr[m.joint(n).id] for n in scene.JOINT_NAMES])
        self._qvel_adr = np.array([m.jnt_dofadr[m.joint(n).id] for n in scene.JOINT_NAMES])
        self._actuator_ids = np.array([m.actuator(n).id for n in scene.ACTUATOR_NAMES])
        # Cartesian action units: tip translation (m) for agent 1, rotation (rad) for agent 2.
        self._twist_per_action = np.array([config.max_translation_step] * 3
                                          + [config.max_rotation_step] * 3, np.float32)
        self._mocap_id = int(m.body_mocapid[m.body("hole").id])
        self._shaft_body = m.body("shaft").id
        self._shaft_root = int(m.body_rootid[self._shaft_body])
        self._ft_site = m.site("ft_sensor").id
        self._tip_site = m.site("shaft_tip").id
        self._contact_geoms = np.flatnonzero((m.geom_contype > 0) | (m.geom_conaffinity > 0))
        force_id, torque_id = m.sensor("ft_force").id, m.sensor("ft_torque").id
        self._ft_adr = np.concatenate([
            m.sensor_adr[force_id] + np.arange(3), m.sensor_adr[torque_id] + np.arange(3)])
        self.joint_range = np.array([m.jnt_range[m.joint(n).id] for n in scene.JOINT_NAMES],
                                    dtype=np.float32)
        self._start_qpos = np.asarray(config.start_qpos, dtype=np.float32)
        if config.start_curriculum:
            self._ik_seed = self._nominal_aligned_qpos()

        self.action_size = 6
        self.agent_action_indices = AGENT_ACTION_INDICES
        self._build_observation_layout()

        if config.backend == "mjx":
            self.mjx_model = mjx.put_model(m, impl="jax")
            # The F/T reading at the start pose (gravity load only) is the first "previous" reading.
            # C MuJoCo computes it: a jitted mjx.forward would cost a compile (~10 s on a CPU) for
            # one call, and every step recomputes all but the state it carries.
            data = mujoco.MjData(m)
            data.qpos[self._qpos_adr] = self._start_qpos
            data.ctrl[self._actuator_ids] = self._start_qpos
            mujoco.mj_forward(m, data)
            self._init_data = mjx.put_data(m, data, impl="jax")
        else:
            self.mjx_model = None
            self._init_data = KinematicData(
                qpos=jnp.asarray(self._start_qpos), qvel=jnp.zeros(6), mocap_pos=jnp.zeros((1, 3)),
                mocap_quat=jnp.array([[1.0, 0, 0, 0]]), sensordata=jnp.zeros(6), time=jnp.zeros(()))

    @property
    def compiler_options(self) -> dict[str, Any] | None:
        """The XLA options for the programs that step this env (:func:`compiler_options`)."""
        return compiler_options(self.config.backend)

    def _nominal_aligned_qpos(self) -> np.ndarray:
        """Joint angles with the tip aligned ``curriculum_top_height`` above the nominal hole: the
        seed from which every curriculum start is solved (a few Newton steps reach any drawn pose)."""
        c = self.config
        rot = kinematics.quaternion_to_rotation(
            kinematics.axis_angle_quaternion([1.0, 0.0, 0.0], c.hole_tilt))
        target = jnp.asarray(c.hole_pos, jnp.float32) + rot @ jnp.array([0.0, 0.0, c.curriculum_top_height])
        solve = jax.jit(full_float32(lambda p, r, q: kinematics.inverse_kinematics(
            p, r, q, iterations=80, bounds=jnp.asarray(self.joint_range))))
        q, res_pos, res_rot = solve(target, rot, jnp.asarray(self._start_qpos))
        if not (float(res_pos) < 1e-5 and float(res_rot) < 1e-4):
            raise ValueError(f"no aligned pose above the nominal hole (residual {float(res_pos):.2e} m, "
                             f"{float(res_rot):.2e} rad): the hole is out of the arm's reach")
        return np.asarray(q, np.float32)

    # ------------------------------------------------------------------ layout
    def _build_observation_layout(self) -> None:
        """S = (P_G, P_M, h, q_G, q_M) (Eq 17-18) plus the optional extras; o_i index into S."""
        fields = [("P_G", 3, 0), ("P_M", 3, 0), ("h", 1, 0), ("q_G", 4, 1), ("q_M", 4, 1)]
        if self.config.obs_joint_angles:
            fields.append(("joint_angles", 6, -1))  # shared by both agents
        if self.config.obs_relative_pose:
            pos, rot = (-1, -1) if self.config.obs_shared_relative_pose else (0, 1)
            fields += [(name, 3, owner) for name, owner in zip(_RELATIVE_POSE_FIELDS, (pos, pos, rot, rot))]
        if self.config.obs_wrench:
            fields.append(("wrench", 6, -1))
        if self.config.obs_wrench_rate:
            fields.append(("wrench_rate", 6, -1))
        if self.config.obs_wrench_history:
            fields.append(("wrench_history", 6 * self.config.obs_wrench_history, -1))
        if self.config.obs_privileged_pose:
            fields += [(f"privileged_{name}", 3, _CRITIC_ONLY) for name in _RELATIVE_POSE_FIELDS]
        layout, agents, start = {}, ([], []), 0
        for name, size, owner in fields:
            idx = np.arange(start, start + size)
            layout[name] = idx
            for agent in (0, 1) if owner == -1 else () if owner == _CRITIC_ONLY else (owner,):
                agents[agent].extend(idx.tolist())
            start += size
        self.obs_layout = layout
        self.obs_size = start
        self.agent_obs_indices = tuple(np.array(a, dtype=np.int32) for a in agents)

    def _relative_pose(self, tip_rot: jax.Array, hole_rot: jax.Array,
                       geo: rewards.Geometry) -> list[jax.Array]:
        """The ``obs_relative_pose`` entries of the tip against the hole of ``hole_rot`` / ``geo``."""
        # The task is decided at 0.4 mm and 1°, far below the metre and radian scale of the
        # other inputs: the *_fine copies saturate at a few mm / degrees to resolve them.
        rot_err = hole_rot.T @ kinematics.rotation_error_vector(tip_rot, hole_rot)
        return [geo.tip_in_hole, jnp.tanh(geo.tip_in_hole / self.config.obs_fine_position),
                rot_err, jnp.tanh(rot_err / self.config.obs_fine_angle)]

    def _observe(self, qpos: jax.Array, hole_pos: jax.Array, hole_rot: jax.Array,
                 tip_pos: jax.Array, tip_rot: jax.Array, geo: rewards.Geometry,
                 readings: jax.Array | None = None,
                 physical: tuple[jax.Array, rewards.Geometry] | None = None) -> jax.Array:
        """S of the observed hole pose (``hole_pos``, ``hole_rot``, ``geo`` measured from it);
        ``readings`` the sensor's rows (``info['ft_readings']``) when the wrench is observed;
        ``physical`` the physical hole's (rotation, geometry) for ``obs_privileged_pose``."""
        parts = [hole_pos, tip_pos, geo.depth[None], geo.quat_hole, geo.quat_tip]
        if self.config.obs_joint_angles:
            parts.append(qpos)
        if self.config.obs_relative_pose:
            parts += self._relative_pose(tip_rot, hole_rot, geo)
        c = self.config
        if c.obs_wrench or c.obs_wrench_rate or c.obs_wrench_history:
            scaled = readings / jnp.asarray(uncertainty.reading_scale(c))
            if c.obs_wrench:
                parts.append(scaled[0])
            if c.obs_wrench_rate:
                parts.append(scaled[0] - scaled[1])  # = rate / limit: scale is limit·ΔT
            if c.obs_wrench_history:
                parts.append(scaled[1:1 + c.obs_wrench_history].reshape(-1))
        if c.obs_privileged_pose:
            parts += self._relative_pose(tip_rot, *physical)
        return jnp.concatenate(parts).astype(jnp.float32)

    # ------------------------------------------------------------------ reset
    @full_float32
    def sample_hole(self, key: jax.Array) -> tuple[jax.Array, jax.Array]:
        """A hole pose (P_G, q_G) drawn from the configured ranges (Sec 5.3)."""
        c = self.config
        k_pos, k_tilt, k_yaw = jax.random.split(key, 3)
        shift = jax.random.uniform(k_pos, (2,), minval=-1.0, maxval=1.0) * jnp.asarray(c.hole_pos_range)
        # fold_in for the draws added later, and only when they are on: the poses of configs
        # without them stay the ones drawn before they existed.
        height = jnp.zeros(1)
        if c.hole_height_range > 0:
            height = c.hole_height_range * jax.random.uniform(jax.random.fold_in(key, 1), (1,),
                                                              minval=-1.0, maxval=1.0)
        pos = jnp.asarray(c.hole_pos, jnp.float32) + jnp.concatenate([shift, height])
        tilt = c.hole_tilt + c.hole_tilt_range * jax.random.uniform(k_tilt, (), minval=-1.0, maxval=1.0)
        tilt_axis = jnp.array([1.0, 0.0, 0.0])
        if c.hole_tilt_axis_range > 0:
            azimuth = c.hole_tilt_axis_range * jax.random.uniform(jax.random.fold_in(key, 2), (),
                                                                  minval=-1.0, maxval=1.0)
            tilt_axis = jnp.stack([jnp.cos(azimuth), jnp.sin(azimuth), 0.0])
        yaw = c.hole_yaw_range * jax.random.uniform(k_yaw, (), minval=-1.0, maxval=1.0)
        quat = kinematics.quaternion_multiply(
            kinematics.axis_angle_quaternion(tilt_axis, tilt),
            kinematics.axis_angle_quaternion([0.0, 0.0, 1.0], yaw))
        return pos, quat

    def reset_inputs(self, key: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        """``reset(key)`` as ``reset_with_hole(*reset_inputs(key))``: its own key and the hole pose
        it draws. Apart, so that one compiled ``reset_with_hole`` serves another experiment's poses."""
        key, k_hole = jax.random.split(key)
        return (key, *self.sample_hole(k_hole))

    @full_float32
    def reset(self, key: jax.Array) -> State:
        return self.reset_with_hole(*self.reset_inputs(key))

    @full_float32
    def reset_with_hole(self, key: jax.Array, hole_pos: jax.Array, hole_quat: jax.Array,
                        difficulty: jax.Array | None = None, paper_prob: jax.Array | None = None,
                        pose_error: jax.Array | None = None) -> State:
        """Reset with a given hole pose, so one compiled env can run any experiment's poses.

        ``hole_pos`` / ``hole_quat`` are the pose the controller is told; with ``hole_*_error``
        the physical hole is that pose moved by a drawn error of the magnitudes ``pose_error``
        (lateral m, axial m, tilt rad, yaw rad; default the config's), so one compiled env serves
        every error size. ``difficulty`` and ``paper_prob`` set the start-state curriculum
        (``start_curriculum``; defaults 0 and ``curriculum_paper_prob``). All three stay in
        ``State.info`` across auto-resets, where the trainer may change them."""
        c = self.config
        key, k_start = jax.random.split(key)
        obs_hole_pos = hole_pos = jnp.asarray(hole_pos, jnp.float32)
        hole_quat = jnp.asarray(hole_quat, jnp.float32)
        if c.round_yaw_invariant and c.task == "round":
            hole_quat = kinematics.swing_quaternion(hole_quat)
        obs_hole_rot = hole_rot = kinematics.quaternion_to_rotation(hole_quat)
        if c.start_curriculum:
            difficulty = jnp.zeros((), jnp.float32) if difficulty is None else difficulty
            paper_prob = (jnp.asarray(c.curriculum_paper_prob, jnp.float32) if paper_prob is None
                          else paper_prob)
        # The error's size depends on whether this is a paper start, so that draw comes first here.
        paper_first = (jax.random.uniform(jax.random.fold_in(k_start, 5)) < paper_prob
                       if c.curriculum_pose_error > 0 else None)
        extra = {}
        if c.pose_uncertain:
            magnitudes = (jnp.asarray(uncertainty.pose_error_magnitudes(c)) if pose_error is None
                          else jnp.asarray(pose_error, jnp.float32))
            drawn = magnitudes
            if paper_first is not None:
                grown = uncertainty.curriculum_error_scale(difficulty, c)
                # U[0, 1) < paper_prob: a noise-free env (paper_prob 1) always draws a paper start.
                drawn = magnitudes * jnp.where(paper_first, 1.0, grown)
            # fold_in, not another split: the key stream of everything else stays as it was.
            error = uncertainty.draw_pose_error(jax.random.fold_in(k_start, 2), drawn,
                                                c.pose_error_distribution)
            hole_pos, hole_quat = uncertainty.physical_hole(obs_hole_pos, hole_quat, error)
            hole_rot = kinematics.quaternion_to_rotation(hole_quat)
            extra.update(obs_hole_pos=obs_hole_pos, obs_hole_rot=obs_hole_rot, pose_error=magnitudes,
                         hole_error=error)
        if c.randomizes_physics:
            extra.update(uncertainty.draw_physics(jax.random.fold_in(k_start, 3), c))
        if c.admittance:
            extra["compliance"] = jnp.zeros(6, jnp.float32)
        qpos = jnp.asarray(self._start_qpos)
        if c.start_noise > 0:
            noise = jax.random.uniform(k_start, (6,), minval=-1.0, maxval=1.0) * c.start_noise
            qpos = jnp.clip(qpos + noise, self.joint_range[:, 0], self.joint_range[:, 1])
        curriculum = {}
        if c.start_curriculum:
            # fold_in, not another split: without the curriculum the key stream stays as it was.
            qpos, paper, level = self._curriculum_start(jax.random.fold_in(k_start, 1), qpos,
                                                        hole_pos, hole_rot, difficulty, paper_prob,
                                                        paper_first)
            curriculum = {"difficulty": jnp.asarray(difficulty, jnp.float32),
                          "paper_prob": jnp.asarray(paper_prob, jnp.float32),
                          "paper_start": paper.astype(jnp.float32),
                          "start_level": level.astype(jnp.float32)}
        data = self._reset_data(qpos, hole_pos, hole_quat)
        tip_pos, tip_rot = kinematics.tip_pose(qpos)
        geo = rewards.geometry(tip_pos, tip_rot, hole_pos, hole_rot, self.config)
        geo_obs = (rewards.geometry(tip_pos, tip_rot, obs_hole_pos, obs_hole_rot, c)
                   if c.pose_uncertain else geo)
        ft = self.sensed_wrench(data)
        readings = None
        if c.keeps_ft_reading:
            first = uncertainty.noisy_reading(jax.random.fold_in(k_start, 4), ft, c)
            # No earlier reading exists: the history starts as the first one, a rate of zero.
            readings = jnp.tile(first[None], (uncertainty.readings_depth(c), 1))
            extra["ft_readings"] = readings
        obs = self._observe(qpos, obs_hole_pos, obs_hole_rot, tip_pos, tip_rot, geo_obs, readings,
                            physical=(hole_rot, geo))
        zero = jnp.zeros((), jnp.float32)
        info = {
            "rng": key,
            "step": jnp.zeros((), jnp.int32),
            "target": qpos,
            "prev_ft": ft,
            "hole_pos": hole_pos,
            "hole_rot": hole_rot,
            "prev_potential": rewards.potential(geo, self.config).astype(jnp.float32),
            "episode_return": zero,
            "next_obs": obs,
            "terminated": zero,
            "truncated": zero,
            "local_rewards": jnp.zeros(2, jnp.float32),
            **curriculum,
            **extra,
        }
        return State(data=data, obs=obs, reward=zero, done=zero, metrics=self._zero_metrics(),
                     info=info)

    def _curriculum_start(self, key: jax.Array, q_paper: jax.Array, hole_pos: jax.Array,
                          hole_rot: jax.Array, difficulty: jax.Array, paper_prob: jax.Array,
                          paper_drawn: jax.Array | None = None
                          ) -> tuple[jax.Array, jax.Array, jax.Array]:
        """(start joint angles, whether they are the paper's start pose, the drawn level u) for one
        episode; u is 1 for a paper start. ``paper_drawn``: the paper-start draw, when the caller
        needed it first (else drawn here with ``paper_prob``)."""
        c = self.config
        k_u, k_paper, k_dir, k_lat, k_noise = jax.random.split(key, 5)
        d = jnp.clip(difficulty, 0.0, 1.0)
        u = jax.random.uniform(k_u) * d
        if c.curriculum_frontier_share > 0:
            # fold_in: without a frontier the key stream stays as it was.
            k_front, k_at = jax.random.split(jax.random.fold_in(key, 9))
            at_frontier = jnp.maximum(d - c.curriculum_frontier_width * jax.random.uniform(k_at), 0.0)
            u = jnp.where(jax.random.uniform(k_front) < c.curriculum_frontier_share, at_frontier, u)
        share = c.curriculum_axis_share
        bottom = -(c.success_depth - c.curriculum_bore_margin)
        height = bottom + jnp.clip(u / share, 0.0, 1.0) * (c.curriculum_top_height - bottom)
        direction = jax.random.uniform(k_dir, (), maxval=2 * math.pi)
        lateral = jax.random.uniform(k_lat) * c.curriculum_lateral_slope * jnp.maximum(height, 0.0)
        offset = jnp.stack([lateral * jnp.cos(direction), lateral * jnp.sin(direction), height])
        target_rot = hole_rot
        if c.curriculum_top_angle > 0:
            # fold_in: the draws above keep the key stream they had without the turn.
            k_axis, k_angle = jax.random.split(jax.random.fold_in(key, 7))
            axis = jax.random.normal(k_axis, (3,))
            axis = axis / jnp.maximum(jnp.linalg.norm(axis), 1e-6)
            angle = (jax.random.uniform(k_angle) * c.curriculum_top_angle
                     * jnp.clip(height / c.curriculum_top_height, 0.0, 1.0))
            turn = kinematics.quaternion_to_rotation(kinematics.axis_angle_quaternion(axis, angle))
            target_rot = hole_rot @ turn
        q_axis, res_pos, res_rot = kinematics.inverse_kinematics(
            hole_pos + hole_rot @ offset, target_rot, jnp.asarray(self._ik_seed), iterations=12,
            bounds=jnp.asarray(self.joint_range))
        blend = jnp.clip((u - share) / (1.0 - share), 0.0, 1.0)
        noise = jax.random.uniform(k_noise, (6,), minval=-1.0, maxval=1.0) * c.curriculum_joint_noise
        qpos = jnp.clip(q_axis + blend * (q_paper - q_axis + noise),
                        self.joint_range[:, 0], self.joint_range[:, 1])
        # A pose the few Newton steps did not reach (out of reach, or a far hole) falls back to the
        # paper's start rather than starting off the axis it claims.
        converged = (res_pos < 1e-4) & (res_rot < 1e-3)
        drawn = jax.random.uniform(k_paper) < paper_prob if paper_drawn is None else paper_drawn
        paper = drawn | ~converged
        return jnp.where(paper, q_paper, qpos), paper, jnp.where(paper, 1.0, u)

    def _reset_data(self, qpos: jax.Array, hole_pos: jax.Array, hole_quat: jax.Array):
        data = self._init_data
        data = data.replace(
            qpos=data.qpos.at[self._qpos_adr].set(qpos) if self.config.backend == "mjx" else qpos,
            mocap_pos=data.mocap_pos.at[self._mocap_id].set(hole_pos),
            mocap_quat=data.mocap_quat.at[self._mocap_id].set(hole_quat),
        )
        if self.config.backend == "mjx":
            data = data.replace(ctrl=data.ctrl.at[self._actuator_ids].set(qpos))
            if self.config.start_noise > 0 or self.config.start_curriculum:
                # Only a randomized start pose changes the resting F/T reading.
                data = mjx.forward(self.mjx_model, data)
        return data

    def control_hole(self, state: State) -> tuple[jax.Array, jax.Array]:
        """(P_G, R_G) of the hole as the controller is told it: the frame of the observation, of
        Cartesian actions and of the scripted controllers. The physical hole is
        ``state.info['hole_pos']`` / ``['hole_rot']``; they differ only with ``hole_*_error``."""
        if self.config.pose_uncertain:
            return state.info["obs_hole_pos"], state.info["obs_hole_rot"]
        return state.info["hole_pos"], state.info["hole_rot"]

    def joint_angles(self, state: State) -> jax.Array:
        """The six measured joint angles (encoders), rad."""
        return self.joint_angles_of(state.data.qpos)

    def joint_angles_of(self, qpos: jax.Array) -> jax.Array:
        """The six joint angles in the physics data's ``qpos`` (any leading axes, e.g. a recorded
        trace), rad, read at the arm joints' addresses in the MJX model."""
        return qpos[..., self._qpos_adr] if self.config.backend == "mjx" else qpos

    def wrench_reading(self, state: State) -> tuple[jax.Array, jax.Array]:
        """(reading [6], its change over the last step per second [6]) of the F/T sensor as a
        controller sees it (noise included), sensor frame, payload compensated. Without kept
        readings (no noise, no wrench observed) the change is known only as the largest force and
        moment rates of the step, returned on every force and every moment axis."""
        if self.config.keeps_ft_reading:
            rows = state.info["ft_readings"]
            return rows[0], (rows[0] - rows[1]) / self.config.control_dt
        rates = jnp.stack([state.metrics["force_rate"]] * 3 + [state.metrics["torque_rate"]] * 3)
        return state.info["prev_ft"], rates

    @full_float32
    def sensed_wrench(self, data) -> jax.Array:
        """(F, M) at the sensor site in its frame, as the collision test sees it (Sec 5.1.2)."""
        if self.config.backend == "kinematic":
            return jnp.zeros(6, jnp.float32)
        if not self.config.ft_load_compensation:
            return data.sensordata[self._ft_adr]
        # Raw reading minus the tool's weight and inertia = the wrench the contacts put on the tool.
        # cfrc_ext holds exactly that, as a (torque, force) pair about the subtree COM of the root.
        impl = getattr(data, "_impl", data)
        torque, force = -impl.cfrc_ext[self._shaft_body, :3], -impl.cfrc_ext[self._shaft_body, 3:]
        rot = data.site_xmat[self._ft_site]
        offset = data.site_xpos[self._ft_site] - data.subtree_com[self._shaft_root]
        return jnp.concatenate([rot.T @ force, rot.T @ (torque - jnp.cross(offset, force))])

    def _zero_metrics(self) -> dict[str, jax.Array]:
        names = [f"reward/{t}" for t in REWARD_TERMS]
        names += [f"reward_part/{p}" for p in REWARD_PARTS]
        names += ["episode_return", "episode_length", "success", "collision", "out_of_workspace",
                  "nan", "nan_action", "lateral_error", "orientation_error", "depth",
                  "force_rate", "torque_rate"]
        if self.config.start_curriculum:
            names += ["paper_start", "start_level"]
        return {n: jnp.zeros((), jnp.float32) for n in names}

    # ------------------------------------------------------------------ step
    def _physics(self, data, target_prev: jax.Array, target: jax.Array, info: dict | None = None):
        """(data after one control step, the admittance offset after it or None); ``info`` holds
        the episode's physics factors and admittance offset when those are configured."""
        c = self.config
        if c.backend == "kinematic":
            return data.replace(qpos=target, qvel=(target - target_prev) / c.control_dt,
                                time=data.time + c.control_dt), None
        n = c.substeps
        ramp_steps = max(1, int(math.ceil(n * _RAMP_FRACTION)))
        fractions = jnp.minimum(jnp.arange(1, n + 1, dtype=jnp.float32) / ramp_steps, 1.0)
        model = self.mjx_model
        if c.randomizes_physics:
            model = uncertainty.episode_model(model, info, self._contact_geoms, self._actuator_ids)

        if not c.admittance:
            def substep(d, fraction):
                ctrl = target_prev + fraction * (target - target_prev)
                d = d.replace(ctrl=d.ctrl.at[self._actuator_ids].set(ctrl))
                return mjx.step(model, d), None

            data, _ = jax.lax.scan(substep, data, fractions)
            return data, None

        # One Jacobian per control step: the offsets are millimetres, the map barely changes.
        to_joints = compliance.joint_map(target, c.cartesian_damping)
        update = compliance.make_update(c)

        def compliant_substep(carry, fraction):
            d, x_c = carry
            ctrl = target_prev + fraction * (target - target_prev) + to_joints @ x_c
            d = mjx.step(model, d.replace(ctrl=d.ctrl.at[self._actuator_ids].set(ctrl)))
            impl = getattr(d, "_impl", d)
            wrench = compliance.contact_wrench_at_tip(
                impl.cfrc_ext[self._shaft_body], d.subtree_com[self._shaft_root],
                d.site_xpos[self._tip_site])
            return (d, update(x_c, wrench)), None

        (data, x_c), _ = jax.lax.scan(compliant_substep, (data, info["compliance"]), fractions)
        return data, x_c

    @full_float32
    def twist_per_action(self, target: jax.Array, hole_pos: jax.Array, hole_rot: jax.Array) -> jax.Array:
        """Cartesian action units at servo targets ``target``: hole-frame tip translation (m, 3)
        and rotation (rad, 3) per unit action; finer sideways near the hole with
        ``fine_lateral_step``."""
        c = self.config
        coarse = jnp.asarray(self._twist_per_action)
        if c.fine_lateral_step <= 0 and c.fine_rotation_step <= 0 and c.axial_step_per_error <= 0:
            return coarse
        tip_pos, tip_rot = kinematics.tip_pose(target)
        rel = hole_rot.T @ (tip_pos - hole_pos)
        off_axis = jnp.linalg.norm(rel[:2])
        # 0 inside the fine region, 1 beyond twice its radius or height: a ramp, not a switch.
        outside = jnp.maximum(off_axis / c.fine_lateral_radius, rel[2] / c.fine_lateral_height)
        blend = jnp.clip(outside - 1.0, 0.0, 1.0)
        # Rotation is fine only by height: the bore bounds the tilt, not the approach, and a tip
        # that reaches the axis still turned far off it must keep full-size rotations to align.
        blend_rot = jnp.clip(rel[2] / c.fine_lateral_height, 0.0, 1.0)

        def scale(fine, full, blend):
            return fine + (full - fine) * blend if fine > 0 else jnp.asarray(full, jnp.float32)

        if c.lateral_step_per_error > 0:
            lateral = jnp.clip(c.lateral_step_per_error * off_axis, c.fine_lateral_step,
                               c.max_translation_step)
        else:
            lateral = scale(c.fine_lateral_step, c.max_translation_step, blend)
        if c.rotation_step_per_error > 0:
            error = kinematics.rotation_angle(hole_rot.T @ tip_rot)
            rotation = jnp.clip(c.rotation_step_per_error * error, c.fine_rotation_step,
                                c.max_rotation_step)
        else:
            rotation = scale(c.fine_rotation_step, c.max_rotation_step, blend_rot)
        if c.axial_step_per_error > 0:
            goal = -0.5 * (c.success_depth + c.hole_depth)   # the goal's height in the hole frame
            axial = jnp.clip(c.axial_step_per_error * jnp.abs(rel[2] - goal), c.fine_axial_step,
                             c.max_translation_step)[None]
        else:
            axial = coarse[2:3]
        return jnp.concatenate([jnp.stack([lateral, lateral]), axial, jnp.stack([rotation] * 3)])

    @full_float32
    def joint_step_of(self, action: jax.Array, target: jax.Array, hole_pos: jax.Array,
                      hole_rot: jax.Array) -> jax.Array:
        """Joint increments (rad) that ``action`` asks for from the servo targets ``target``."""
        c = self.config
        if c.action_space == "joint":
            return action * c.max_joint_step
        twist_hole = action * self.twist_per_action(target, hole_pos, hole_rot)
        twist = jnp.concatenate([hole_rot @ twist_hole[:3], hole_rot @ twist_hole[3:]])
        return _limited_joint_step(twist, target, c.cartesian_damping, c.max_joint_step,
                                   c.cartesian_refinement, c.cartesian_newton)

    @full_float32
    def action_of_twist(self, twist: jax.Array, target: jax.Array, hole_pos: jax.Array,
                        hole_rot: jax.Array, damping: float | None = None) -> jax.Array:
        """The action that moves the tip by ``twist`` (world-frame [dp, dω]) as far as one step
        allows, keeping its direction: the inverse of ``joint_step_of`` (used by the expert).
        The joint step it makes is the damped-least-squares one with ``damping`` (default: the
        env's ``cartesian_damping``), in either action space."""
        c = self.config
        damping = c.cartesian_damping if damping is None else damping
        if c.action_space == "joint":
            return jnp.clip(_limited_joint_step(twist, target, damping, c.max_joint_step)
                            / c.max_joint_step, -1.0, 1.0)
        # The env solves a Cartesian action with its own damping, which shortens the twist along
        # the Jacobian's weak directions (at 0.01, the reward-only presets', the expert's descent
        # drifted into the wall: MJX collisions at 0 mm); its refinement passes shorten it less,
        # and the search's slow descent, which does not steer back to the axis in the bore, still
        # drifted 0.4 mm into the wall over 70-90 mm of bore under one pass. So ask for the twist
        # whose step under the env's solve is the step of ``twist`` at ``damping``. With the
        # Newton correction the env aims at the pose the action names (within 0.0003 mm with one
        # refinement pass), and the plain twist is that.
        if damping != c.cartesian_damping and c.cartesian_newton == 0:
            twist = _twist_for_damping(twist, kinematics.tip_jacobian(target), c.cartesian_damping,
                                       c.cartesian_refinement, damping)
        action = (jnp.concatenate([hole_rot.T @ twist[:3], hole_rot.T @ twist[3:]])
                  / self.twist_per_action(target, hole_pos, hole_rot))
        # Shrink the whole twist into the box rather than clipping each axis, so it keeps pointing
        # at the goal; the joint limit may shrink it further inside the env.
        return action * jnp.minimum(1.0, 1.0 / (jnp.max(jnp.abs(action)) + 1e-12))

    @full_float32
    def step(self, state: State, action: jax.Array) -> State:
        c = self.config
        action = jnp.asarray(action, jnp.float32)
        bad_action = jnp.any(~jnp.isfinite(action))
        # Documented clip: non-finite entries become 0 (no motion), the rest is clipped to [-1, 1].
        action = jnp.clip(jnp.where(jnp.isfinite(action), action, 0.0), -1.0, 1.0)
        target_prev = state.info["target"]
        ctl_pos, ctl_rot = self.control_hole(state)
        target = jnp.clip(target_prev + self.joint_step_of(action, target_prev, ctl_pos, ctl_rot),
                          self.joint_range[:, 0], self.joint_range[:, 1])
        joint_step = target - target_prev

        data, x_c = self._physics(state.data, target_prev, target, state.info)
        qpos = data.qpos[self._qpos_adr] if c.backend == "mjx" else data.qpos
        qvel = data.qvel[self._qvel_adr] if c.backend == "mjx" else data.qvel
        ft = self.sensed_wrench(data)
        blew_up = ~(jnp.all(jnp.isfinite(qpos)) & jnp.all(jnp.isfinite(qvel)) & jnp.all(jnp.isfinite(ft)))
        qpos_safe = jnp.where(jnp.isfinite(qpos), qpos, 0.0)
        ft_safe = jnp.where(jnp.isfinite(ft), ft, 0.0)

        hole_pos, hole_rot = state.info["hole_pos"], state.info["hole_rot"]
        tip_pos, tip_rot = kinematics.tip_pose(qpos_safe)
        geo = rewards.geometry(tip_pos, tip_rot, hole_pos, hole_rot, c)

        if c.backend == "mjx":
            collision = rewards.collision_detected(ft_safe, state.info["prev_ft"], c) & ~blew_up
        elif c.kinematic_walls:
            collision = rewards.wall_contact(geo, tip_rot, hole_rot, c) & ~blew_up
        else:
            collision = jnp.zeros((), bool)
        success = rewards.is_success(geo, c) & ~collision & ~blew_up
        left = (rewards.left_workspace(geo, c) | blew_up) & ~success
        terms, parts = rewards.reward_terms(geo, joint_step, success, collision, left,
                                            state.info["prev_potential"], c)
        # A blown-up env gets only the workspace penalty; its NaN geometry must not reach the batch.
        terms = {k: jnp.where(blew_up, jnp.where(k == "R_workspace", c.collision_penalty, 0.0), v)
                 for k, v in terms.items()}
        reward = sum(terms.values())
        local_rewards = jnp.stack([terms["R_1"], terms["R_2"]])
        if c.local_shaping:
            prev_geo = rewards.geometry(*kinematics.tip_pose(self.joint_angles(state)), hole_pos,
                                        hole_rot, c)
            local_rewards = local_rewards + jnp.where(blew_up, 0.0,
                                                      rewards.local_shaping(geo, prev_geo, c))

        steps = state.info["step"] + 1
        terminated = success | collision | left
        truncated = (steps >= c.max_episode_steps) & ~terminated
        done = terminated | truncated
        readings = None
        if c.keeps_ft_reading:
            reading = uncertainty.noisy_reading(jax.random.fold_in(state.info["rng"], 5), ft_safe, c)
            readings = jnp.concatenate([reading[None], state.info["ft_readings"][:-1]])
        geo_obs = (rewards.geometry(tip_pos, tip_rot, ctl_pos, ctl_rot, c) if c.pose_uncertain
                   else geo)
        next_obs = self._observe(qpos_safe, ctl_pos, ctl_rot, tip_pos, tip_rot, geo_obs, readings,
                                 physical=(hole_rot, geo))
        episode_return = state.info["episode_return"] + reward

        rate = jnp.abs(ft_safe - state.info["prev_ft"]) / c.control_dt
        f32 = lambda x: jnp.asarray(x, jnp.float32)
        metrics = {f"reward/{k}": v for k, v in terms.items()}
        metrics.update({f"reward_part/{k}": v for k, v in parts.items()})
        metrics.update({
            "episode_return": episode_return,
            "episode_length": f32(steps),
            "success": f32(success),
            "collision": f32(collision),
            "out_of_workspace": f32(left & ~blew_up),
            "nan": f32(blew_up),
            "nan_action": f32(bad_action),
            "lateral_error": f32(geo.lateral),
            "orientation_error": f32(geo.orientation_error),
            "depth": f32(geo.depth),
            "force_rate": f32(jnp.max(rate[:3])),
            "torque_rate": f32(jnp.max(rate[3:])),
        })
        if c.start_curriculum:
            metrics["paper_start"] = state.info["paper_start"]
            metrics["start_level"] = state.info["start_level"]
        metrics = {k: jnp.where(jnp.isfinite(v), v, 0.0).astype(jnp.float32) for k, v in metrics.items()}

        info = dict(state.info)
        info.update({
            "step": steps,
            "target": jnp.where(blew_up, target_prev, target),
            "prev_ft": ft_safe,
            "prev_potential": rewards.potential(geo, c).astype(jnp.float32),
            "episode_return": episode_return,
            "next_obs": next_obs,
            "terminated": f32(terminated),
            "truncated": f32(truncated),
            "local_rewards": local_rewards.astype(jnp.float32),
        })
        if readings is not None:
            info["ft_readings"] = readings
        if x_c is not None:
            info["compliance"] = jnp.where(blew_up | ~jnp.all(jnp.isfinite(x_c)), 0.0, x_c)
        stepped = State(data=data, obs=next_obs, reward=f32(reward), done=f32(done),
                        metrics=metrics, info=info)
        return self._auto_reset(stepped, done)

    def _auto_reset(self, state: State, done: jax.Array) -> State:
        rng, key = jax.random.split(state.info["rng"])
        # What the trainer or the evaluation set per env lives on across episodes.
        kept = {k: state.info[k] for k in ("difficulty", "paper_prob", "pose_error") if k in state.info}
        fresh = self.reset_with_hole(*self.reset_inputs(key), **kept) if kept else self.reset(key)
        pick = lambda new, old: jnp.where(done, new, old)
        data = jax.tree.map(pick, fresh.data, state.data)
        keep = ("next_obs", "terminated", "truncated", "local_rewards")
        info = {k: (v if k in keep else jax.tree.map(pick, fresh.info[k], v))
                for k, v in state.info.items()}
        info["rng"] = jnp.where(done, fresh.info["rng"], rng)
        return state.replace(data=data, obs=pick(fresh.obs, state.obs), info=info)


def _limited_joint_step(twist: jax.Array, qpos: jax.Array, damping: float, max_joint_step: float,
                        refinement: int = 0, newton: int = 0) -> jax.Array:
    """Damped-least-squares joint increment for a tip twist, with ``refinement`` passes of
    iterative refinement towards the undamped solution and ``newton`` passes of correction on the
    forward kinematics towards the tip pose the twist names, shrunk as a whole to the joint limit."""

    def solve(error: jax.Array, q: jax.Array) -> jax.Array:
        jac = kinematics.tip_jacobian(q)
        normal = jac.T @ jac + damping * jnp.eye(6, dtype=jac.dtype)
        dq = jnp.linalg.solve(normal, jac.T @ error)
        for _ in range(refinement):
            dq = dq + jnp.linalg.solve(normal, jac.T @ (error - jac @ dq))
        return dq

    dq = solve(twist, qpos)
    if newton:
        # The linear step leaves the curvature of the arm's motion (a 10 mm descent ends ~0.05 mm
        # off its line even with two refinement passes, close to the undamped inverse); measured
        # against the goal pose it shrinks with the square of the step.
        pos0, rot0 = kinematics.tip_pose(qpos)
        goal_pos, goal_rot = pos0 + twist[:3], kinematics.rotation_vector_matrix(twist[3:]) @ rot0
        for _ in range(newton):
            pos, rot = kinematics.tip_pose(qpos + dq)
            error = jnp.concatenate([goal_pos - pos, kinematics.rotation_error_vector(rot, goal_rot)])
            dq = dq + solve(error, qpos + dq)
    return dq * jnp.minimum(1.0, max_joint_step / (jnp.max(jnp.abs(dq)) + 1e-12))


def _twist_for_damping(twist: jax.Array, jac: jax.Array, env_damping: float, refinement: int,
                       damping: float) -> jax.Array:
    """The twist whose joint step under the env's solve (``env_damping`` with ``refinement``
    passes) is the damped-least-squares step of ``twist`` at ``damping``.

    Along a singular direction of the Jacobian (value σ; r = env_damping / (σ² + env_damping))
    the env's step is (1 - r^(k+1)) / σ of the twist there, the asked one σ / (σ² + damping);
    their ratio, (σ² + env_damping) / ((σ² + damping) Σ_{j<=k} r^j), has no 1/σ, so the arm's
    singular start pose needs no special case."""
    u, s, _ = jnp.linalg.svd(jac)
    s2 = s * s
    r = env_damping / (s2 + env_damping)
    series = sum(r ** j for j in range(refinement + 1))
    return u @ ((s2 + env_damping) / ((s2 + damping) * series) * (u.T @ twist))


@functools.lru_cache(maxsize=None)
def _cached_env(config: EnvConfig) -> AssemblyEnv:
    return AssemblyEnv(config)


def make_env(config: EnvConfig | None = None, /, **fields: Any) -> AssemblyEnv:
    """The env ``config`` names (default ``EnvConfig()``), with ``fields`` (:class:`EnvConfig`
    fields by name, validated) replacing its own: ``make_env(config)``, ``make_env(task="round",
    backend="kinematic")``. Envs of equal configs are one object (built once)."""
    if config is not None and not isinstance(config, EnvConfig):
        raise TypeError(f"make_env takes an EnvConfig (or fields by name), got {config!r}")
    base = config or EnvConfig()
    unknown = set(fields) - {f.name for f in base.__dataclass_fields__.values()}
    if unknown:
        raise TypeError(f"unknown EnvConfig field(s): {', '.join(sorted(unknown))}")
    return _cached_env(base.replace(**fields) if fields else base)
