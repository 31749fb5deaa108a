"""Environment configuration: every paper constant and every choice the paper leaves open.

Section and equation numbers refer to the paper (``shared/paper.txt``): "Multi-agent deep
reinforcement learning-based robotic arm assembly research", PLOS ONE 2025.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

from mjx_assembly.configs import (ConfigError, check_bools, check_choices, check_non_negative,
                                  check_numbers, check_positive)


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Shaft-hole assembly task. Defaults are the paper preset unless a docstring says otherwise."""

    task: Literal["square", "round"] = "square"
    """Which hole: 'square' (25 mm shaft) or 'round' (40 mm shaft), Sec 4.2.2."""

    backend: Literal["mjx", "kinematic"] = "mjx"
    """'mjx': full contact physics. 'kinematic': joints follow their targets exactly, no contact and
    no force sensing (a fast toy of the same task, for CPU learning tests and reward experiments)."""

    kinematic_walls: bool = True
    """'kinematic' only: any overlap of the shaft with the hole's walls, rim or bottom ends the
    episode as a collision (R_F, Eq 22), tested on the shaft's corners (square) or rim (round) at
    its tip face and where its edges cross the top of the straight wall. In MJX such contact trips the 50 N/s
    F/T test at once, so without this a toy-trained policy that brushes a wall with 0.38 mm of its
    0.4 mm gap succeeds in the toy and collides on the real env (measured, benchmarks/LEVERS_CPU.md).
    False: the shaft passes through the walls (only the tip's pose at the success depth counts)."""

    # --- geometry (Sec 4.2.2) ---
    shaft_width: float | None = None
    """Square edge or round diameter of the shaft in m; None: 0.025 (square) / 0.040 (round)."""

    clearance: float = 0.0008
    """Diametral assembly clearance in m (hole width minus shaft width), 0.8 mm in the paper."""

    hole_depth: float = 0.100
    """Depth of the hole in m (100 mm)."""

    # --- timing (Table 3) ---
    control_dt: float = 0.1
    """ΔT, seconds of simulated time per env step (Table 3)."""

    physics_dt: float = 0.005
    """Physics timestep. 5 ms keeps the 0.4 mm per-side gap stable under stiff servos and
    ``solref`` 0.01 (MuJoCo needs timeconst >= 2 dt); 2 ms behaved the same in the insertion tests."""

    solver_iterations: int = 8
    """Newton iterations of the constraint solver (MJX runs all envs to the slowest)."""

    solver_ls_iterations: int = 8
    """Line-search iterations of the constraint solver."""

    # --- actions (Sec 3.5.2, Eq 19-20) ---
    max_joint_step: float = math.radians(3.0)
    """Largest joint increment per step in rad: an action of ±1 moves a servo target by this. With
    ``action_space='cartesian'`` it still bounds every joint's increment (the whole step shrinks)."""

    action_space: Literal["joint", "cartesian"] = "joint"
    """'joint' (the paper, Eq 19-20): the six numbers are joint increments; agent 1 moves joints 1-3,
    agent 2 joints 4-6. 'cartesian' (not in the paper): agent 1 gives the tip's translation and
    agent 2 its rotation, both along the hole frame's axes, mapped to joint increments by damped least
    squares on the tip Jacobian. The split by agent is the paper's own (position / orientation), but
    a tip error maps to actions without the configuration-dependent inverse Jacobian the joint space
    asks the actor to learn, and one action unit is the same distance everywhere."""

    max_translation_step: float = 0.01
    """'cartesian' only: tip translation per step and hole-frame axis at action ±1, m (10 mm: the
    354 mm approach takes ~40 steps, and 0.4 mm of clearance is 0.04 action units)."""

    max_rotation_step: float = math.radians(2.0)
    """'cartesian' only: tip rotation per step about each hole-frame axis at action ±1, rad."""

    cartesian_damping: float = 1e-4
    """'cartesian' only: damped-least-squares regularisation of the Jacobian inverse (m², rad²)."""

    cartesian_refinement: int = 0
    """'cartesian' only: passes of iterative refinement of the damped-least-squares joint step
    towards the undamped one; each shrinks the step's error along a singular direction of the
    Jacobian (value σ) by damping / (σ² + damping), and along a vanishing σ the step stays damped.
    0 (default): the damped step alone. At damping 0.01 a 10 mm descent in the bore drifts about
    0.3 mm sideways, most of the 0.4 mm gap, that the actor must cancel each step; with one pass
    0.01-0.02 mm (benchmarks/LEVERS_CPU.md, session 32). At gpu_rl's randomized hole poses one
    descent step drifts 0.17 mm (median of 64; p90 0.46) plain and 0.037 mm (p90 0.06) with one
    pass; with two 0.05 mm, the arm's curvature, which ``cartesian_newton`` removes
    (benchmarks/RESULTS.md, session 42)."""

    cartesian_newton: int = 0
    """'cartesian' only: passes of correction on the forward kinematics after the linear step:
    each measures where the joint step puts the tip against the pose the action names and solves
    the Jacobian again for the difference, as a controller interpolating in Cartesian space would.
    The correction is solved as the step is (``cartesian_damping``, ``cartesian_refinement``): at
    gpu_rl's poses one pass leaves a 10 mm descent 0.015 mm off its line (median; p90 0.07) on the
    damped solve, 0.0003 mm (p90 0.0005) with one refinement pass. 0 (default): the linear step
    alone (0.037 mm with one refinement pass)."""

    fine_lateral_step: float = 0.0
    """'cartesian' only: lateral tip translation per step at action ±1 near the hole, m; 0 keeps
    ``max_translation_step`` everywhere (default). Near the hole means within
    ``fine_lateral_radius`` of its axis and below ``fine_lateral_height`` above the entrance, ramping
    back to the coarse scale over as much again. A deterministic actor's error is roughly a constant
    fraction of an action unit: at 10 mm per unit, a clone that drifts 0.0035 units sideways moves
    0.035 mm per step and meets the wall (0.4 mm) halfway down the bore (measured,
    benchmarks/LEVERS_CPU.md); at 1 mm per unit the same error is 0.0035 mm. The axial scale stays
    coarse so the insertion is no slower."""

    fine_rotation_step: float = 0.0
    """'cartesian' only: tip rotation per step at action ±1 below the hole's entrance, rad,
    ramping up to ``max_rotation_step`` at ``fine_lateral_height`` above it (by height alone, so a
    tip that reaches the axis still turned far off it aligns at full speed); 0 keeps
    ``max_rotation_step`` everywhere (default). Inside the bore
    the shaft tolerates about 0.4 mm / 100 mm ≈ 0.23° of tilt: at 2° per unit any exploratory
    rotation there collides, so a learner without demonstrations never sees an insertion."""

    rotation_step_per_error: float = 0.0
    """'cartesian' only: with > 0, the tip rotation per step at action ±1 is this times the tip's
    current orientation error from the observed hole axis, kept within [``fine_rotation_step``,
    ``max_rotation_step``], in place of the ramp by height; 0 (default): the ramp. The unit then
    follows the quantity it controls rather than the zone the tip is in: a shaft turned 6° off
    above the entrance still turns in coarse steps, an aligned one in the bore in fine ones; at 0.5
    a saturated action towards alignment halves the error. Needs ``fine_rotation_step`` > 0 (the
    smallest unit, so that an aligned shaft can still turn)."""

    lateral_step_per_error: float = 0.0
    """'cartesian' only: with > 0, the lateral tip translation per step at action ±1 is this times
    the tip's current distance from the observed hole axis, kept within [``fine_lateral_step``,
    ``max_translation_step``], in place of the zone of ``fine_lateral_radius`` /
    ``fine_lateral_height``; 0 (default): the zone. As with ``rotation_step_per_error``, a saturated
    action towards the axis at 0.5 halves the distance, at 100 mm as at 1 mm, and an actor's
    constant bias moves a tip on the axis by a fraction of ``fine_lateral_step`` only. Needs
    ``fine_lateral_step`` > 0."""

    axial_step_per_error: float = 0.0
    """'cartesian' only: with > 0, the tip translation along the hole axis per step at action ±1 is
    this times the tip's distance from the axial goal, midway between ``success_depth`` and the
    bottom (``hole_depth``) of the observed hole, kept within [``fine_axial_step``,
    ``max_translation_step``]; 0 (default): ``max_translation_step`` everywhere. Farther than one
    full step from the goal the unit is the full one; at 1, the saturated descent that enters the
    last full step lands on the goal instead of the bottom, so the actor need not grade its final
    step: on the toy, two full steps from 81-85 mm deep (starts of difficulty 0.025) end on the
    bottom, a collision (benchmarks/LEVERS_CPU.md, session 32)."""

    fine_axial_step: float = 0.0005
    """The smallest axial unit, m, with ``axial_step_per_error`` > 0 (a tip at the goal can still
    move)."""

    fine_lateral_radius: float = 0.002
    """Lateral distance from the hole's axis, m, inside which ``fine_lateral_step`` applies."""

    fine_lateral_height: float = 0.01
    """Height above the hole's entrance, m, below which ``fine_lateral_step`` applies."""

    # --- observations (Eq 17-18) ---
    obs_joint_angles: bool = False
    """Append the six joint angles to the state (not in the paper; helps learning)."""

    obs_relative_pose: bool = False
    """Append the tip pose relative to the hole (not in the paper): agent 1 gets the tip position in
    the hole frame, in m and as tanh(x / ``obs_fine_position``); agent 2 the rotation error vector
    in the hole frame, in rad and as tanh(ω / ``obs_fine_angle``). The fine copies resolve the sub-millimetre scale of the task."""

    obs_shared_relative_pose: bool = False
    """With ``obs_relative_pose``: both agents get the whole relative pose (position and rotation
    error). The paper's split (Eq 17-18) leaves the position agent blind to the orientation, so it
    cannot learn to hold its descent until the shaft is aligned."""

    obs_fine_position: float = 0.005
    """Scale of the fine position copy, tanh(x / scale), m (with ``obs_relative_pose``)."""

    obs_fine_angle: float = math.radians(3.0)
    """Scale of the fine rotation copy, tanh(ω / scale), rad (with ``obs_relative_pose``)."""

    # --- rewards (Eq 21-30) ---
    success_reward: float = 100.0
    """r_vc of Eq 21."""

    step_reward_weight: float = 1.0
    """Weight of the per-step terms R_1 and R_2 (Eq 24-29), also the local critics' rewards; 1: the
    paper. They pay a shaft that hovers in the virtual space up to 1 + e + π ≈ 6.9 per step, worth
    ~680 at γ = 0.99, so finishing (r_vc = 100, plus ``success_value_bonus``) is worth only a seventh
    more than never finishing, a margin a critic's error easily hides. 0 leaves the
    potential-based shaping (which pays every policy that never ends the same) and r_vc as the
    only rewards for progress."""

    success_value_bonus: bool = False
    """Add to R_g the discounted value of staying in the hole forever, max(R_1 + R_2)·γ/(1 − γ).
    Under Eq 21-30 as printed, hovering inside the virtual sphere earns up to 1 + e + π ≈ 6.9 per
    step, worth ~690 at γ = 0.99, against a one-time r_vc = 100 that ends the episode: the optimal
    policy never inserts. With the bonus, finishing is never worth less than hovering. Off in the
    paper preset."""

    collision_penalty: float = -100.0
    """r_f of Eq 22; also charged for leaving the workspace and for a physics blow-up, so that
    ending an episode early is never a way out of the per-step angle penalty."""

    sigma: float = 2.0
    """Virtual-space ratio σ (Table 3): the shaping radius is VS = σ·φ, φ the hole width."""

    lambda_z: float = 0.5
    """λ of Eq 25, weight of the vertical approach term; the paper only says λ ∈ (0, 1)."""

    position_tolerance: float = 0.001
    """l of Eq 21 in m: lateral offset of the tip from the hole axis allowed for success. Inside
    the hole the walls already bound it by clearance/2·√2 ≈ 0.57 mm (square)."""

    angle_tolerance: float = math.radians(1.0)
    """β of Eq 21 in rad: orientation error allowed for success (the clearance allows ≈0.46°)."""

    success_depth: float = 0.095
    """h of Eq 21/26 in m: insertion depth that counts as assembled. 5 mm short of the 100 mm bottom
    so that success never requires pressing on the bottom."""

    symmetric_orientation: bool = False
    """Measure orientation error modulo the hole's symmetry (square: four 90° yaws; round: the axis
    alone) in R_2 and in the success test. Off in the paper preset, where Eq 29 compares full
    quaternions."""

    insertion_reward: Literal["paper", "increasing"] = "paper"
    """'paper': r_in = exp(1 − h_s/h) as printed in Eq 26, which *falls* from e to 1 as the shaft goes
    deeper. 'increasing': r_in = exp(h_s/h), rising from 1 to e, the stated range and intent."""

    shaping_potential: float = 0.0
    """Weight of potential-based shaping γΦ(s') − Φ(s) with Φ = −distance(tip, entrance)/VS (Ng et
    al. 1999; keeps the optimal policy). 0 in the paper preset."""

    shaping_target_depth: float = 0.0
    """Depth below the entrance, m, of the point the shaping potential measures the distance to. 0:
    the entrance P_G itself, as Eq 24-25 measure; then the potential *falls* as the shaft goes down
    the bore, so a learner without demonstrations is paid to stop at the entrance. The
    ``success_depth`` makes every millimetre towards the assembled pose pay."""

    shaping_orientation: float = 0.0
    """Weight per rad of orientation error in the shaping potential (0: position only). Outside the
    virtual sphere no term of Eq 21-30 rewards turning the shaft towards the hole's axis, and the
    paper's start is 120° off it."""

    shaping_lateral_scale: float = 0.0
    """With > 0 the position part of the shaping potential is −log(1 + L / scale) − |z − z_t| / VS
    (L the tip's distance from the hole axis, z − z_t its height above the shaping target, hole
    frame) in place of the straight distance over VS, m: every halving of L pays alike, at 100 mm as
    at 0.2 mm, where the straight distance pays 0.4 mm of the bore's clearance as 1% of VS. 0
    (default): the straight distance."""

    shaping_angle_scale: float = 0.0
    """With > 0 the orientation part of the shaping potential is −w_β log(1 + Δβ / scale), rad, in
    place of −w_β Δβ: every halving of the error pays alike, down to the bore's 0.23° of tilt.
    0 (default): linear. Needs ``shaping_orientation`` > 0."""

    local_shaping: bool = False
    """Add each agent's own part of the shaping term to its local reward (DMDDPG's local critics):
    the position part to agent 1, the orientation part to agent 2; the global reward is unchanged.
    Without it the local rewards are R_1 and R_2 alone, zero outside the virtual sphere, so the
    rotation agent's local critic has nothing to learn on the approach."""

    gamma: float = 0.99
    """Discount γ (Table 3), the task's and the learner's alike: the potential-based shaping term
    γΦ(s') − Φ(s) keeps the optimal policy only with the discount the learner bootstraps with, and
    ``success_value_bonus`` is a discounted sum, so the one value lives here and the trainer's
    (n-step) targets read it."""

    # --- collision test (Sec 5.1.2) ---
    force_rate_limit: float = 50.0
    """F_max: largest per-axis rate of change of the sensed force, N/s."""

    torque_rate_limit: float = 0.5
    """M_max: largest per-axis rate of change of the sensed moment, N·m/s."""

    ft_load_compensation: bool = True
    """Test the sensor reading with the tool's own load removed (its weight and inertia: what an
    F/T sensor's payload compensation does), which leaves the contact wrench. The paper's threshold
    assumes motion-induced changes are negligible (Sec 5.1.2); on this model the raw reading changes
    by up to 0.66 N·m/s at full joint speed, above M_max, so False makes free motion "collide"."""

    # --- episodes ---
    max_episode_steps: int = 1000
    """Step limit (truncation, bootstrapped). 1000 steps = 100 s, above the paper's slowest trial."""

    workspace_radius: float = 0.6
    """The tip leaving this sphere around the hole entrance ends the episode (charged like a
    collision). The start pose is 0.354 m from the default hole."""

    # --- hole pose per episode (Sec 5.3) ---
    hole_pos: tuple[float, float, float] = (0.0, 1.2, 0.85)
    """Nominal P_G of Eq 32, m."""

    hole_pos_range: tuple[float, float] = (0.0, 0.0)
    """Half-ranges (x, y) in m of a uniform shift of the hole in the working plane (experiments 2, 4)."""

    hole_tilt: float = 0.0
    """Tilt of the hole about the world x axis in rad (experiments 3, 4 use 45°)."""

    hole_tilt_range: float = 0.0
    """Half-range in rad of a uniform extra tilt about x, for training on a spread of tilts."""

    hole_yaw_range: float = 0.0
    """Half-range in rad of a uniform yaw of the hole about its own axis."""

    hole_height_range: float = 0.0
    """Half-range in m of a uniform shift of the hole along the world vertical (z)."""

    hole_tilt_axis_range: float = 0.0
    """Half-range in rad of the direction of the tilt axis in the horizontal plane, measured from
    the world x axis: 0 tilts about x as in Sec 5.3; π draws the tilt axis uniformly among all
    horizontal axes, so the hole leans towards any side."""

    round_yaw_invariant: bool = False
    """Round hole: drop the hole's yaw about its own axis from every pose the env is given (the
    frame kept is the shortest rotation from the world vertical to the hole axis), so that the
    observation, the action frame and the tests see one frame per axis direction and a policy
    cannot depend on a yaw the round hole's shape does not have. No effect on the square hole,
    whose yaw is physical. Off: the pose as given, as in the paper."""

    # --- uncertainty: the hole the controller is told about vs the hole that is there ---
    hole_lateral_error: float = 0.0
    """Distance, m, between the observed and the physical hole entrance in the observed hole's
    plane, in a direction drawn uniformly per episode. The physical hole (contacts, the success and
    collision tests, the rewards) moves; the observation, the Cartesian action frame and the
    scripted controllers keep the observed pose. A fixture or a camera locates a hole to about a
    millimetre and a degree; 0 (default): the controller is told the exact pose, as in the paper."""

    hole_axial_error: float = 0.0
    """Offset, m, of the physical entrance along the observed hole axis, sign drawn per episode
    (positive: the entrance lies higher than observed)."""

    hole_tilt_error: float = 0.0
    """Angle, rad, between the physical and the observed hole axis: a tilt about an axis in the
    observed entrance plane drawn uniformly per episode, pivoting about the entrance centre."""

    hole_yaw_error: float = 0.0
    """Rotation, rad, of the physical hole about its own axis, sign drawn per episode (the round
    hole cannot tell)."""

    pose_error_distribution: Literal["fixed", "uniform"] = "fixed"
    """'fixed': every episode's error has exactly the magnitudes above, in a random direction (the
    condition of a robustness table). 'uniform': each magnitude is drawn from U(0, value) per
    episode, a spread to train on."""

    ft_noise_force: float = 0.0
    """Std, N, of Gaussian white noise added to each force axis of every F/T reading the
    observation and the controllers see. The collision test judges the noise-free contact wrench:
    it stands for damage to the parts, which sensor noise does not cause."""

    ft_noise_torque: float = 0.0
    """Std, N·m, of the same noise on each moment axis."""

    contact_friction: float = 1.0
    """MJX only: sliding friction coefficient of the shaft and of the hole's surfaces, so of every
    contact between them (MuJoCo takes the larger of a pair, so both carry it). 1.0, MuJoCo's
    default, is the physics every MJX number in this repo was measured with; dry steel on steel is
    ~0.5-0.8, lubricated ~0.1-0.2. It sets the first touch of a tilted bore's wall: sliding down
    it at 0.1 mm per step trips the 0.5 N·m/s test at 1.0 (0.76-0.92 N·m/s) and passes it at 0.3
    (benchmarks/tilt_probe.py, benchmarks/RESULTS.md)."""

    friction_range: float = 0.0
    """MJX only: relative half-range r of a per-episode factor U(1 − r, 1 + r) on
    ``contact_friction``. r < 1."""

    servo_gain_range: float = 0.0
    """MJX only: relative half-range r of a per-episode factor U(1 − r, 1 + r) on each position
    servo's stiffness kp, drawn per joint (a real arm's gains are tuned per cell and drift with
    load). r < 1."""

    # --- force feedback in the observation (not in the paper; both agents read it) ---
    obs_wrench: bool = False
    """Append the wrist F/T reading (payload compensated, with ``ft_noise_*``) to the state, in the
    sensor frame, force over F_max·ΔT and moment over M_max·ΔT (``force_rate_limit``,
    ``torque_rate_limit``, ``control_dt``): 1 is the largest change the collision test lets through
    in one step, so a reading of about 1 is one release away from a collision. Zeros on the
    kinematic toy, which has no contact forces."""

    obs_wrench_rate: bool = False
    """Append the reading's per-axis change over the last step over F_max / M_max: 1 is the collision
    test's limit."""

    obs_wrench_history: int = 0
    """Append this many earlier readings (most recent first, scaled as ``obs_wrench``)."""

    obs_privileged_pose: bool = False
    """Append to S, for the global critic only, the tip's pose in the *physical* hole's frame: the
    four ``obs_relative_pose`` entries (position, rotation error and their fine copies, 12 numbers)
    measured from the hole the shaft really meets. No agent's o_i holds them (DDPG's one actor
    reads the union of the agents' entries), so the actors act on the observed pose and the wrench
    alone while the critic that trains them sees where the hole is: an asymmetric actor-critic
    (Pinto et al. 2018), for a hole pose error the actors can only find by searching. Without a
    pose error they equal the observed entries. A deployment passes anything there (zeros)."""

    # --- compliance and hole geometry (not in the paper; off by default) ---
    admittance: bool = False
    """MJX only: an admittance loop around the position servos, at every physics step: the servo
    targets yield to the contact wrench as a spring-damper about the shaft tip (a remote centre of
    compliance), x_c' = (W − K x_c) / D, with W the payload-compensated contact force and moment
    about the tip and the offset x_c added to the commanded tip pose. Actions still move the
    commanded pose as before. The stiff servos alone turn a 0.1 mm interference into ~5 N, the
    collision test's whole budget for one step (benchmarks/contact_probe.py, benchmarks/RESULTS.md)."""

    admittance_stiffness: tuple[float, float] = (50.0, 2.0)
    """K of the admittance: (translation N/m, rotation N·m/rad)."""

    admittance_damping: tuple[float, float] = (1000.0, 20.0)
    """D of the admittance: (translation N·s/m, rotation N·m·s/rad). Explicit integration at
    ``physics_dt`` against the arm's ~5e4 N/m contact stiffness needs D > 5e4·dt/2; the servos'
    ~100 rad/s bandwidth asks for D well above K_contact/100."""

    hole_chamfer: float = 0.0
    """Square hole only: width, m, of a 45° chamfer on the entrance edges (e.g. 0.001). 0: the
    paper's sharp edge (default). The round hole's capsule ring already has a rounded 5 mm lip."""

    # --- start pose ---
    start_qpos: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    """Joint angles at reset, rad; the paper starts at θ = 0 (Sec 5.1.1)."""

    start_noise: float = 0.0
    """Half-range in rad of uniform per-joint noise added to the start pose."""

    # --- start-state curriculum (not in the paper; off in the paper preset) ---
    start_curriculum: bool = False
    """Start episodes between the goal and the paper's start pose (a reverse curriculum that needs
    no demonstrations): a draw u ~ U(0, d), d the difficulty in ``State.info`` that the trainer
    raises as the success rate rises, places the tip on the hole axis from just short of the
    success depth (u = 0) up to ``curriculum_top_height`` above the entrance (u = ``curriculum_axis_share``),
    aligned with the hole, by inverse kinematics of the drawn hole pose; beyond that the joints
    blend towards ``start_qpos``, reached at u = 1. A share ``curriculum_paper_prob`` of episodes
    starts at ``start_qpos`` whatever d. Evaluation switches this off."""

    curriculum_top_height: float = 0.03
    """Height above the entrance, m, where the along-axis part of the curriculum ends."""

    curriculum_axis_share: float = 0.5
    """Share of the difficulty range spent on the hole axis; the rest blends towards the start."""

    curriculum_bore_margin: float = 0.008
    """The deepest start lies this far short of ``success_depth``, m: one full axial step
    (``max_translation_step``, 10 mm) from there lands between the success depth and the bottom 5 mm
    below it. From deeper, the step that reaches the success depth hits the bottom, and the easiest
    level would teach the learner not to push."""

    curriculum_lateral_slope: float = 0.2
    """Above the entrance, a start is shifted sideways by up to this times its height (a cone
    that opens upwards, so that aiming at the entrance is learnt, not only descending)."""

    curriculum_top_angle: float = 0.0
    """Above the entrance, a start is also turned about a random axis by up to this angle (rad)
    times its height over ``curriculum_top_height``; 0: aligned on the axis. Without it every
    on-axis start is exactly aligned, so the rotation agent never learns to correct an error
    before the joint blend hands it several degrees at once, and its own exploration noise
    tilts the shaft past the bore's ≈0.23° before it enters."""

    curriculum_joint_noise: float = 0.05
    """Uniform per-joint noise, rad, on the blended starts, scaled by how far the blend went."""

    curriculum_paper_prob: float = 0.2
    """Share of episodes that start at ``start_qpos`` whatever the difficulty."""

    curriculum_frontier_share: float = 0.0
    """Share of the curriculum's starts drawn from u ~ U(d − ``curriculum_frontier_width``, d)
    instead of U(0, d); 0 (default): none. Drawn over [0, d] alone, the level being learnt gets
    ever fewer episodes as d grows, while the solved levels carry the success rate that promotes."""

    curriculum_frontier_width: float = 0.1
    """Width in u of the frontier that ``curriculum_frontier_share`` draws from."""

    curriculum_pose_error: float = 0.0
    """Difficulty at which a curriculum start's hole pose error reaches the ``hole_*_error``
    magnitudes; from ``curriculum_pose_error_from`` up to it they grow linearly from none. Up to 2:
    beyond 1 the starts have reached the paper's pose and the difficulty goes on growing the error
    alone (with ``curriculum_pose_error_from`` 1, the start range first, then the error). Paper
    starts and envs of ``paper_prob`` 1 (the trainer's noise-free envs) always draw the full error,
    so the success the trainer reports at the paper's start is the full task's (a curriculum start
    whose inverse kinematics fails falls back to the paper's pose with the scaled error). 0
    (default): every episode draws the full error. Without it a start at the entrance on the
    physical axis enters only where the drawn error is small, and a search that would be learnt on
    small errors is never reached (RESULTS.md, sessions 36-39)."""

    curriculum_pose_error_from: float = 0.0
    """Difficulty below which curriculum starts draw no pose error (with ``curriculum_pose_error``)."""

    def __post_init__(self) -> None:
        check_numbers(self)
        check_bools(self)
        check_choices(self)
        check_positive(self, "clearance", "hole_depth", "control_dt", "physics_dt", "max_joint_step",
                       "sigma", "position_tolerance", "angle_tolerance", "success_depth",
                       "force_rate_limit", "torque_rate_limit", "workspace_radius",
                       "max_translation_step", "max_rotation_step", "cartesian_damping",
                       "obs_fine_position", "obs_fine_angle", "curriculum_top_height")
        if self.shaft_width is not None and self.shaft_width <= 0:
            raise ConfigError(f"shaft_width must be > 0, got {self.shaft_width}")
        if self.physics_dt > self.control_dt:
            raise ConfigError("physics_dt must not exceed control_dt")
        ratio = self.control_dt / self.physics_dt
        if abs(ratio - round(ratio)) > 1e-6:
            raise ConfigError(
                f"control_dt ({self.control_dt}) must be a whole multiple of physics_dt ({self.physics_dt})")
        if not 0.0 < self.lambda_z < 1.0:
            raise ConfigError(f"lambda_z must lie in (0, 1) (Eq 25), got {self.lambda_z}")
        if self.success_depth > self.hole_depth:
            raise ConfigError("success_depth must not exceed hole_depth")
        if not 0.0 <= self.fine_lateral_step <= self.max_translation_step:
            raise ConfigError(f"fine_lateral_step must lie in [0, max_translation_step = "
                              f"{self.max_translation_step}], got {self.fine_lateral_step}")
        if self.obs_shared_relative_pose and not self.obs_relative_pose:
            raise ConfigError("obs_shared_relative_pose needs obs_relative_pose")
        # A unit that follows the error shrinks to its fine floor, so it needs one.
        for per_error, fine in (("rotation_step_per_error", "fine_rotation_step"),
                                ("lateral_step_per_error", "fine_lateral_step")):
            k, floor = getattr(self, per_error), getattr(self, fine)
            if k < 0 or (k > 0 and floor <= 0):
                raise ConfigError(f"{per_error} must be >= 0, and > 0 only with {fine} > 0, "
                                  f"got {k} ({fine} {floor})")
        if self.cartesian_refinement < 0:
            raise ConfigError(f"cartesian_refinement must be >= 0, got {self.cartesian_refinement}")
        if self.cartesian_newton < 0:
            raise ConfigError(f"cartesian_newton must be >= 0, got {self.cartesian_newton}")
        if self.axial_step_per_error < 0 or not 0.0 < self.fine_axial_step <= self.max_translation_step:
            raise ConfigError(f"axial_step_per_error must be >= 0 and fine_axial_step in (0, "
                              f"max_translation_step = {self.max_translation_step}], got "
                              f"{self.axial_step_per_error} and {self.fine_axial_step}")
        if not 0.0 <= self.fine_rotation_step <= self.max_rotation_step:
            raise ConfigError(f"fine_rotation_step must lie in [0, max_rotation_step = "
                              f"{self.max_rotation_step}], got {self.fine_rotation_step}")
        if not (self.fine_lateral_radius > 0 and self.fine_lateral_height > 0):
            raise ConfigError("fine_lateral_radius and fine_lateral_height must be > 0")
        if self.max_translation_step > 0.05 or self.max_rotation_step > math.radians(10):
            raise ConfigError("max_translation_step above 50 mm or max_rotation_step above 10° per "
                              "step is outside the task's safety model")
        if self.max_joint_step > math.radians(10):
            raise ConfigError("max_joint_step above 10° per step is outside the task's safety model")
        if self.max_episode_steps < 1:
            raise ConfigError("max_episode_steps must be >= 1")
        if not 0.0 <= self.gamma <= 1.0:
            raise ConfigError("gamma must lie in [0, 1]")
        if len(self.start_qpos) != 6:
            raise ConfigError("start_qpos needs six joint angles")
        if len(self.hole_pos) != 3 or len(self.hole_pos_range) != 2:
            raise ConfigError("hole_pos needs (x, y, z) and hole_pos_range needs (dx, dy)")
        if not 0.0 <= self.hole_tilt_axis_range <= math.pi:
            raise ConfigError(f"hole_tilt_axis_range must lie in [0, π], got {self.hole_tilt_axis_range}")
        check_non_negative(self, "hole_pos_range", "start_noise", "hole_tilt_range", "hole_yaw_range",
                           "hole_height_range",
                           "shaping_potential", "shaping_orientation", "step_reward_weight",
                           "curriculum_lateral_slope", "curriculum_joint_noise", "curriculum_top_angle",
                           "shaping_lateral_scale", "shaping_angle_scale")
        if not 0.0 < self.curriculum_axis_share < 1.0:
            raise ConfigError(f"curriculum_axis_share must lie in (0, 1), got {self.curriculum_axis_share}")
        if not (0.0 <= self.curriculum_frontier_share <= 1.0 and 0.0 < self.curriculum_frontier_width <= 1.0):
            raise ConfigError(f"curriculum_frontier_share must lie in [0, 1] and curriculum_frontier_width "
                              f"in (0, 1], got {self.curriculum_frontier_share}, {self.curriculum_frontier_width}")
        if not 0.0 <= self.curriculum_pose_error <= 2.0:
            raise ConfigError(f"curriculum_pose_error must lie in [0, 2], got {self.curriculum_pose_error}")
        if self.curriculum_pose_error > 0 and not (self.start_curriculum and self.pose_uncertain):
            raise ConfigError("curriculum_pose_error needs start_curriculum and a hole_*_error > 0")
        if self.curriculum_pose_error_from != 0 and not (
                0.0 <= self.curriculum_pose_error_from < self.curriculum_pose_error):
            raise ConfigError(f"curriculum_pose_error_from must lie in [0, curriculum_pose_error), got "
                              f"{self.curriculum_pose_error_from} with {self.curriculum_pose_error}")
        if not 0.0 <= self.curriculum_paper_prob <= 1.0:
            raise ConfigError(f"curriculum_paper_prob must lie in [0, 1], got {self.curriculum_paper_prob}")
        if not 0.0 < self.curriculum_bore_margin < self.success_depth:
            raise ConfigError(f"curriculum_bore_margin must lie in (0, success_depth), got "
                              f"{self.curriculum_bore_margin}")
        if self.shaping_angle_scale > 0 and self.shaping_orientation <= 0:
            raise ConfigError("shaping_angle_scale needs shaping_orientation > 0")
        if not 0.0 <= self.shaping_target_depth <= self.hole_depth:
            raise ConfigError(f"shaping_target_depth must lie in [0, hole_depth], got {self.shaping_target_depth}")
        if abs(self.hole_tilt) > math.radians(60):
            raise ConfigError("hole_tilt beyond 60° leaves the arm's reachable approach directions")
        _check_uncertainty(self)

    @property
    def substeps(self) -> int:
        return int(round(self.control_dt / self.physics_dt))

    @property
    def shaft_size(self) -> float:
        if self.shaft_width is not None:
            return self.shaft_width
        return 0.025 if self.task == "square" else 0.040

    @property
    def hole_width(self) -> float:
        """φ: the hole's edge (square) or diameter (round)."""
        return self.shaft_size + self.clearance

    @property
    def virtual_space_radius(self) -> float:
        """VS_φ = σ·φ (Sec 3.5.2)."""
        return self.sigma * self.hole_width

    @property
    def pose_uncertain(self) -> bool:
        """The physical hole may differ from the observed one (any ``hole_*_error`` > 0)."""
        return max(self.hole_lateral_error, self.hole_axial_error, self.hole_tilt_error,
                   self.hole_yaw_error) > 0

    @property
    def keeps_ft_reading(self) -> bool:
        """The state carries the sensor's readings (noise, or the wrench in the observation)."""
        return (self.ft_noise_force > 0 or self.ft_noise_torque > 0 or self.obs_wrench
                or self.obs_wrench_rate or self.obs_wrench_history > 0)

    @property
    def randomizes_physics(self) -> bool:
        """Friction or servo gains are drawn per episode."""
        return self.friction_range > 0 or self.servo_gain_range > 0

    def replace(self, **changes) -> "EnvConfig":
        return dataclasses.replace(self, **changes)

    @property
    def curriculum_top_difficulty(self) -> float:
        """The curriculum's largest difficulty: 1 (the paper's start pose), or beyond it where the
        pose error grows last (``curriculum_pose_error`` > 1)."""
        return max(1.0, self.curriculum_pose_error)

    def without_curriculum(self) -> "EnvConfig":
        """This config with the start-state curriculum off, and the pose-error growth that rides
        on it: every episode starts at ``start_qpos`` and draws the full error."""
        return self.replace(start_curriculum=False, curriculum_pose_error=0.0,
                            curriculum_pose_error_from=0.0)


_FIELD_DEFAULTS = {f.name: f.default for f in dataclasses.fields(EnvConfig)}


def _check_uncertainty(config: EnvConfig) -> None:
    """The uncertainty, force-feedback, compliance and chamfer fields."""
    limits = {"hole_lateral_error": (0.01, "10 mm: beyond it the shaft misses the hole's fixture"),
              "hole_axial_error": (0.01, "10 mm"),
              "hole_tilt_error": (math.radians(10.0), "10°"),
              "hole_yaw_error": (math.radians(45.0), "45°"),
              "ft_noise_force": (10.0, "10 N"), "ft_noise_torque": (1.0, "1 N·m")}
    for name, (top, text) in limits.items():
        value = getattr(config, name)
        if not 0.0 <= value <= top:
            raise ConfigError(f"{name} must lie in [0, {text}], got {value}")
    if not 0.0 < config.contact_friction <= 2.0:
        raise ConfigError(f"contact_friction must lie in (0, 2], got {config.contact_friction!r}")
    for name in ("friction_range", "servo_gain_range"):
        value = getattr(config, name)
        if not 0.0 <= value < 1.0:
            raise ConfigError(f"{name} must lie in [0, 1) (a relative half-range), got {value}")
    if not 0 <= config.obs_wrench_history <= 16:
        raise ConfigError(f"obs_wrench_history must lie in [0, 16], got {config.obs_wrench_history}")
    for name in ("admittance_stiffness", "admittance_damping"):
        value = getattr(config, name)
        if len(value) != 2:
            raise ConfigError(f"{name} needs (translation, rotation), got {value}")
    if any(v < 0 for v in config.admittance_stiffness):
        raise ConfigError(f"admittance_stiffness must be >= 0, got {config.admittance_stiffness}")
    if any(v <= 0 for v in config.admittance_damping):
        raise ConfigError(f"admittance_damping must be > 0, got {config.admittance_damping}")
    if config.backend == "kinematic":
        for name in ("admittance", "friction_range", "servo_gain_range", "contact_friction"):
            if getattr(config, name) != _FIELD_DEFAULTS[name]:
                raise ConfigError(f"{name} needs backend 'mjx': the kinematic toy has no contact "
                                  "forces, friction or servos")
    if config.admittance and not config.ft_load_compensation:
        raise ConfigError("admittance needs ft_load_compensation: the loop yields to the contact "
                          "wrench, not to the tool's weight")
    if not 0.0 <= config.hole_chamfer <= 0.005:
        raise ConfigError(f"hole_chamfer must lie in [0, 5 mm], got {config.hole_chamfer}")
    if config.hole_chamfer > 0 and config.task != "square":
        raise ConfigError("hole_chamfer applies to the square hole; the round hole's capsule ring "
                          "already has a rounded 5 mm lip")


EXPERIMENTS = (1, 2, 3, 4, 5)
"""The hole-pose experiments: the four of Sec 5.3 (Table 6) and the hole anywhere (5)."""

PAPER_EXPERIMENTS = (1, 2, 3, 4)
"""The experiments of the paper's Table 6, what ``eval.py --experiment all`` runs."""

RANDOMIZED_HOLE = {"hole_pos_range": (0.1, 0.1), "hole_tilt": 0.34906585, "hole_tilt_range": 0.47996554}
"""The hole pose drawn per episode for one policy of all four experiments of Sec 5.3: experiment
4's position ±0.1 m and a tilt about x of 20° ± 27.5° (so -7.5° to 47.5°: 0° and 45° inside)."""

ANYWHERE = {**RANDOMIZED_HOLE, "hole_height_range": 0.05, "hole_tilt_axis_range": 3.14159265,
            "hole_yaw_range": 0.17453293}
"""Experiment 5's hole poses: :data:`RANDOMIZED_HOLE`'s, with the tilt about a horizontal axis
drawn in ±180°, a height of ±5 cm and a yaw of ±10° about the hole's own axis."""


def experiment_settings(experiment: int) -> dict[str, object]:
    """The hole-pose settings of ``EnvConfig`` for experiment ``experiment``.

    The four generalization experiments of Sec 5.3: 1: fixed pose; 2: position varied in the
    working plane (±0.1 m in x and y, our choice: the paper gives no range); 3: fixed position,
    hole tilted 45° about x (towards the robot); 4: both. Not in the paper, 5: the hole anywhere
    the arm can reach it (:data:`ANYWHERE`, issue 18 item 7).
    """
    if experiment not in EXPERIMENTS:
        raise ConfigError(f"experiment must be one of {', '.join(map(str, EXPERIMENTS))}, "
                          f"got {experiment!r}")
    if experiment == 5:
        return dict(ANYWHERE)
    vary = experiment in (2, 4)
    tilt = experiment in (3, 4)
    return {"hole_pos_range": (0.1, 0.1) if vary else (0.0, 0.0),
            "hole_tilt": math.radians(45.0) if tilt else 0.0}


def experiment_config(experiment: int, base: EnvConfig | None = None) -> EnvConfig:
    """``base`` (default ``EnvConfig()``) at the hole pose of experiment ``experiment``."""
    return (base or EnvConfig()).replace(**experiment_settings(experiment))
