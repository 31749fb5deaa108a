"""The run configuration (``TrainConfig``) and its named presets.

One config tree, each fact in one place: a run holds the task (``env``, an ``EnvConfig``), the
update (``agent``, an ``AgentConfig``) and how the trainer runs them (the fields here). The task's
``task``, ``backend``, ``max_episode_steps`` and ``gamma`` exist only in the env config, so a run's
env and learner cannot disagree. Every field name is unique across the three, so ``replace`` and
the presets name a setting without saying where it lives.

A preset is data: the settings it changes from the defaults (the paper's, Table 3), each lever's
reason in the docstring of its field and in benchmarks/LEVERS_CPU.md.

config.json holds ``to_dict()``; ``from_dict`` also reads the flat layout of earlier versions (the
shipped checkpoints'), in which the run config repeated the env's fields and listed the others as
``env_overrides`` on top of an ``experiment``.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Literal, Mapping

from mjx_assembly.agents.config import AgentConfig
from mjx_assembly.configs import (ConfigError, check_choices, check_non_negative, check_numbers,
                                  check_positive, field_names, from_json, to_json)
from mjx_assembly.env.config import RANDOMIZED_HOLE, EnvConfig, experiment_config

SCHEMA = 2
"""Version of ``TrainConfig.to_dict``'s layout; 1 (no ``schema`` key) is the flat one before it."""


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One training run. Defaults are the paper preset (Table 3) unless a docstring says otherwise."""

    env: EnvConfig = EnvConfig()
    """The task: hole, physics backend, episode length, discount, observations, rewards, starts."""

    agent: AgentConfig = AgentConfig()
    """The update: algorithm, networks, optimizers, TD3 and behaviour-cloning terms."""

    # --- scale ---
    num_envs: int = 64
    """Parallel envs. The paper ran one Gazebo env; parallel envs are ours. Each env step is one
    transition, so with 64 envs one vector step adds 64 transitions."""

    total_episodes: int = 15000
    """Stop once this many episodes have finished, over all envs (Table 3: 15000)."""

    num_seeds: int = 1
    """Independent learners trained side by side in one program (vmap over seeds)."""

    seed: int = 0
    """Base PRNG seed; with several seeds, seed s uses split(PRNGKey(seed), num_seeds)[s]."""

    # --- feeding the update ---
    batch_size: int = 64
    """Transitions per gradient update (Table 3: 64)."""

    updates_per_step: int = 4
    """Gradient updates per vector step (all envs stepping once). Not in the paper (one env, one
    update per step); with 64 envs, 4 updates of 64 give one sampled transition per new one."""

    reward_scale: float = 1.0
    """Multiplies the global and local rewards before the critics see them (1: paper). The task's
    returns span -100 (collision) to several hundred (success with its value bonus); the critics fit
    targets of order one faster and their gradients do not swamp the actors'."""

    n_step: int = 1
    """Length of the n-step return sum (1: the paper's one-step targets)."""

    # --- exploration (Table 2 line 8: a = π(o) + N) ---
    exploration_noise: float = 0.1
    """Std of the exploration process N in action units (an action of 1 is one max joint step);
    the paper does not give it."""

    exploration_noise_min: float = 0.0
    """With a value > 0, each learner env keeps its own noise std for the whole run, spaced
    geometrically from this value to ``exploration_noise`` over the learner envs (as Ape-X spreads
    epsilon over its actors): some envs explore widely while others stay near the deterministic
    policy and collect the states a fraction of a millimetre off the hole's axis that one wide
    scale collides out of at once. 0: every env uses ``exploration_noise`` (paper)."""

    greedy_fraction: float = 0.0
    """A share of the envs (the last ones, taken from the learner's) that act with the actor alone,
    no exploration noise, so that ``greedy_success_rate`` in metrics.jsonl follows what eval.py
    would measure while training runs (the noisy learner envs' success stays near 0 when noise of
    a tenth of a 1 mm unit random-walks the peg into a 0.4 mm clearance). Their transitions go to
    the replay like any others. 0: off (paper)."""

    noise_type: Literal["gaussian", "ou"] = "gaussian"
    """'gaussian': independent per step. 'ou': Ornstein-Uhlenbeck, reset at every episode start."""

    ou_theta: float = 0.15
    """Mean reversion per step of the OU process."""

    warmup_steps: int = 2000
    """Transitions (over all envs) collected with uniform random actions before learning starts."""

    # --- replay ---
    replay_capacity: int = 1_000_000
    """Transitions the replay buffer holds (rounded up to whole vector steps)."""

    # --- the evaluated actor (not in the paper) ---
    actor_average_rate: float = 0.0
    """With a value > 0, a slow exponential average of the actor's weights, moved this far towards
    the online actor after every learning vector step (a horizon of 1/rate vector steps), is the
    actor that eval.py and the export read. Training does not see it: every env, the noise-free
    ``greedy_fraction`` ones included, acts with the online actor (the envs that acted with the
    lagging average fed the replay with its stale trajectories, and two of four seeds then stalled
    in the bore), so ``greedy_success_rate`` follows the online actor and
    benchmarks/checkpoint_sweep.py measures the average. The online actor of reward-only runs
    flips between assembling and not from one checkpoint to the next; the average held once
    reached (benchmarks/LEVERS_CPU.md, session 12). 0: the online actor (paper)."""

    # --- expert guidance (not in the paper; off in the paper preset) ---
    expert_fraction: float = 0.0
    """Share of the envs (the first round(f·num_envs)) that act with the scripted expert
    (``env.expert.make_expert``) plus ``expert_noise`` instead of the actor, from the first step on, so
    that the replay holds successful insertions that random exploration never finds. Their
    episodes count in ``total_episodes``; ``learner_*`` chunk metrics cover the other envs only."""

    expert_noise: float = 0.0
    """Std of the Gaussian noise on the expert envs' actions, in action units. The expert corrects
    it in closed loop, but a 1 mm / 1° target tolerates little: see benchmarks/LEVERS_CPU.md."""

    expert_align_position: float = 0.0002
    """The expert starts its descent once the lateral error is below this, m (its default 0.2 mm).
    A learner that clones it imprecisely hovers just outside a tight gate and never sees a descent
    label; on the contact-free kinematic toy a gate inside the 1 mm success tolerance is enough."""

    expert_align_angle: float = math.radians(0.2)
    """The expert's orientation gate for the descent, rad (its default 0.2°)."""

    # --- start-state curriculum (with the env's ``start_curriculum``; not in the paper) ---
    curriculum_step: float = 0.05
    """Change of the curriculum difficulty after a chunk (IndustReal's sampling-based curriculum
    steps the same way): up when the episodes started by the curriculum succeed at least
    ``curriculum_promote`` of the time, down below ``curriculum_demote``."""

    curriculum_promote: float = 0.75
    """Success rate of a chunk's curriculum-started episodes at which the difficulty rises."""

    curriculum_demote: float = 0.5
    """Success rate below which it falls back."""

    curriculum_min_episodes: int = 8
    """Curriculum-started episodes a chunk must finish before its rate moves the difficulty."""

    # --- chunks and checkpoints ---
    steps_per_chunk: int = 100
    """Vector steps per chunk (one jitted lax.scan; the host logs between chunks)."""

    checkpoint_every: int = 10
    """Save the whole learner state every this many chunks (a killed run loses at most this)."""

    keep_checkpoints: int = 3
    """Checkpoints kept on disk (the newest)."""

    snapshot_every: int = 0
    """Every this many chunks, also save the evaluated actor alone (kilobytes, all of them kept) in
    ``<out>/snapshots``, a run directory that eval.py, the export and
    benchmarks/checkpoint_sweep.py read like the run's own: the way to choose a checkpoint on
    held-out poses when the whole learner state (the replay: ~1.25 GB at the GPU presets) is too
    large to keep many of. A run evaluated by its slow actor average (``actor_average_rate``) also
    keeps the online actor's in ``<out>/snapshots_online``. 0: none."""

    def __post_init__(self) -> None:
        if not isinstance(self.env, EnvConfig) or not isinstance(self.agent, AgentConfig):
            raise ConfigError("env must be an EnvConfig and agent an AgentConfig")
        check_numbers(self)
        check_choices(self)
        for name in ("num_envs", "total_episodes", "num_seeds", "batch_size", "updates_per_step",
                     "n_step", "steps_per_chunk", "checkpoint_every", "keep_checkpoints",
                     "replay_capacity", "curriculum_min_episodes"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be an integer >= 1, got {getattr(self, name)!r}")
        if self.snapshot_every < 0:
            raise ConfigError(f"snapshot_every must be an integer >= 0, got {self.snapshot_every!r}")
        if self.warmup_steps < 0:
            raise ConfigError(f"warmup_steps must be >= 0, got {self.warmup_steps}")
        check_positive(self, "reward_scale", "expert_align_position", "expert_align_angle")
        check_non_negative(self, "exploration_noise", "expert_noise")
        if not 0.0 <= self.exploration_noise_min <= self.exploration_noise:
            raise ConfigError(f"exploration_noise_min must lie in [0, exploration_noise = "
                              f"{self.exploration_noise}], got {self.exploration_noise_min}")
        if not 0.0 <= self.ou_theta <= 1.0:
            raise ConfigError(f"ou_theta must lie in [0, 1], got {self.ou_theta}")
        if not 0.0 <= self.expert_fraction <= 1.0:
            raise ConfigError(f"expert_fraction must lie in [0, 1], got {self.expert_fraction}")
        if not 0.0 <= self.actor_average_rate <= 1.0:
            raise ConfigError(f"actor_average_rate must lie in [0, 1], got {self.actor_average_rate}")
        if not 0.0 <= self.greedy_fraction < 1.0:
            raise ConfigError(f"greedy_fraction must lie in [0, 1), got {self.greedy_fraction}")
        if self.num_expert_envs + self.num_greedy_envs > self.num_envs:
            raise ConfigError(f"expert_fraction {self.expert_fraction} and greedy_fraction "
                              f"{self.greedy_fraction} leave no room in {self.num_envs} envs "
                              f"({self.num_expert_envs} expert + {self.num_greedy_envs} greedy)")
        if not 0.0 <= self.curriculum_step <= 1.0:
            raise ConfigError(f"curriculum_step must lie in [0, 1], got {self.curriculum_step}")
        if not 0.0 <= self.curriculum_demote <= self.curriculum_promote <= 1.0:
            raise ConfigError(f"curriculum_demote ({self.curriculum_demote}) and curriculum_promote "
                              f"({self.curriculum_promote}) must satisfy 0 <= demote <= promote <= 1")
        if self.replay_slots < self.n_step + 1:
            raise ConfigError("replay_capacity must hold more than n_step vector steps")

    # --- derived ---
    @property
    def replay_slots(self) -> int:
        """Ring-buffer slots T: one per vector step."""
        return max(-(-self.replay_capacity // self.num_envs), 2)

    @property
    def uses_expert(self) -> bool:
        """The scripted expert runs in this config (acting in some envs, or labelling for BC)."""
        return self.expert_fraction > 0 or self.agent.bc_weight > 0

    @property
    def num_expert_envs(self) -> int:
        """Envs driven by the expert: the first round(expert_fraction · num_envs)."""
        return int(round(self.expert_fraction * self.num_envs))

    @property
    def num_greedy_envs(self) -> int:
        """Envs run by the noise-free actor: the last round(greedy_fraction · num_envs), at least
        one when greedy_fraction > 0."""
        return max(1, int(round(self.greedy_fraction * self.num_envs))) if self.greedy_fraction > 0 else 0

    @property
    def warmup_vector_steps(self) -> int:
        """Random-action vector steps before learning; at least n_step so sampling is valid."""
        return max(-(-self.warmup_steps // self.num_envs), self.n_step)

    def replace(self, **changes: Any) -> "TrainConfig":
        """A copy with ``changes``: fields of this class (``env`` and ``agent`` whole included) or of
        ``EnvConfig`` / ``AgentConfig`` by name, which change that part (see ``setting_home``)."""
        parts: dict[str, dict[str, Any]] = {"run": {}, "env": {}, "agent": {}}
        for name, value in changes.items():
            parts[setting_home(name)][name] = value
        env = parts["run"].pop("env", self.env)
        agent = parts["run"].pop("agent", self.agent)
        return dataclasses.replace(self, env=env.replace(**parts["env"]) if parts["env"] else env,
                                   agent=agent.replace(**parts["agent"]) if parts["agent"] else agent,
                                   **parts["run"])

    def to_dict(self) -> dict:
        """config.json's ``config``: the whole tree, every field of every part."""
        return {"schema": SCHEMA, **to_json(self)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "TrainConfig":
        """The config of a config.json's ``config``, in this layout or the earlier flat one;
        ``ConfigError`` (naming the field) for one this version cannot read."""
        data = dict(data)
        schema = data.pop("schema", 1)
        if schema == 1:
            data = _from_flat(data)
        elif schema != SCHEMA:
            raise ConfigError(f"config schema {schema!r} is newer than this version's ({SCHEMA})")
        return from_json(cls, data)


def setting_home(name: str) -> str:
    """Where a setting lives: 'run' (a ``TrainConfig`` field, ``env`` and ``agent`` included),
    'env' (an ``EnvConfig`` field) or 'agent' (an ``AgentConfig`` field); ``ConfigError`` for a name
    none of them has."""
    if name in _HOMES:
        return _HOMES[name]
    raise ConfigError(f"{name!r} is not a setting of TrainConfig, EnvConfig or AgentConfig")


def _homes() -> dict[str, str]:
    homes: dict[str, str] = {}
    for home, cls in (("run", TrainConfig), ("env", EnvConfig), ("agent", AgentConfig)):
        for name in field_names(cls):
            if name in homes:  # a name in two parts would make ``replace`` ambiguous
                raise TypeError(f"setting {name!r} is a field of two configs")
            homes[name] = home
    return homes


_HOMES = _homes()


def _from_flat(data: dict) -> dict:
    """The earlier layout: the run config repeated ``task``, ``backend``, ``max_episode_steps`` and
    ``gamma`` of the env, named an ``experiment``, and held the other env fields as
    ``env_overrides`` applied after both (so an override won). The env is rebuilt exactly as that
    version built it; a discount given twice with two values cannot be read as one run."""
    data = dict(data)
    overrides = data.pop("env_overrides", {})
    overrides = dict(overrides.items() if isinstance(overrides, dict) else overrides)
    overrides = {k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()}
    experiment = data.pop("experiment", 1)
    base = {k: data.pop(k) for k in ("task", "backend", "max_episode_steps", "gamma") if k in data}
    if "gamma" in overrides and "gamma" in base and overrides["gamma"] != base["gamma"]:
        raise ConfigError(f"gamma is given twice ({base['gamma']} for the learner, {overrides['gamma']} "
                          "for the env): a run has one discount")
    unknown = sorted(set(overrides) - set(field_names(EnvConfig)))
    if unknown:
        raise ConfigError(f"env override {unknown[0]!r} is not an EnvConfig field")
    env = experiment_config(experiment, EnvConfig(**base)).replace(**overrides)
    agent = {k: data.pop(k) for k in field_names(AgentConfig) if k in data}
    return {"env": to_json(env), "agent": agent, **data}


def run_identity(config: Mapping[str, Any]) -> tuple[str | None, str | None]:
    """(algorithm, hole) a stored config names, in either layout, without validating the rest:
    for labels and plots, which must read any run directory."""
    agent = config.get("agent") if isinstance(config.get("agent"), Mapping) else config
    env = config.get("env") if isinstance(config.get("env"), Mapping) else config
    task = env.get("task")
    overrides = config.get("env_overrides")
    if isinstance(overrides, Mapping) and "task" in overrides:  # an override won in that layout
        task = overrides["task"]
    return agent.get("algo"), task


# --- presets ----------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class Preset:
    """A named starting point for a run."""

    doc: str
    """What it is for, in a sentence or two (train.py's ``--help``)."""

    settings: Mapping[str, Any]
    """What it changes from ``TrainConfig()``, by setting name (``TrainConfig.replace``)."""



# Not the paper's: batch 64 cannot keep up with 4096 envs. One update of 4096 per 256 new
# transitions (16 updates per vector step of 4096).
_GPU_SCALE = dict(num_envs=4096, batch_size=4096, updates_per_step=16, replay_capacity=4_000_000,
                  warmup_steps=100_000, steps_per_chunk=50)

# The kinematic toy with a start near the hole, short episodes and shaping toward the hole, so that
# a CPU run shows learning within minutes. Not the paper's task difficulty. TD3's twin critics and
# target smoothing keep the small critics from overestimating (without them Q drifted far above the
# returns in this setting); joint angles in the observations (not in the paper's S) made all three
# algorithms learn more reliably.
_CPU = dict(backend="kinematic", num_envs=16, hidden_width=64, total_episodes=2500,
            max_episode_steps=50, batch_size=128, updates_per_step=2, actor_lr=1e-3,
            replay_capacity=50_000, warmup_steps=1000, exploration_noise=0.2, steps_per_chunk=50,
            checkpoint_every=10, twin_critics=True, target_noise=0.2, policy_delay=2,
            shaping_potential=1.0, obs_joint_angles=True)

# The CPU scale of the guided and reward-only presets.
_CPU_SMALL = dict(backend="kinematic", hidden_width=128, batch_size=256, updates_per_step=4,
                  actor_lr=1e-3, replay_capacity=100_000, warmup_steps=1000, steps_per_chunk=50,
                  checkpoint_every=10)

# The levers the guided presets share (benchmarks/LEVERS_CPU.md measures each of them): the paper's
# start pose and success test (1 mm / 1°), which no unguided learner here ever solved, with
# 150-step episodes (the expert needs 64-93 steps). Cartesian actions are what made the learned
# actor precise enough to insert (0/32 deterministic successes with joint actions, 32/32 with
# Cartesian ones, same budget; LEVERS_CPU.md, runs E-H). 1 mm sideways units near the hole took the
# same three seeds from 0/3 to 3/3 on the toy at 60 and at 120 chunks (LEVERS_CPU.md, "Finer
# sideways action units").
_GUIDED = dict(expert_fraction=0.25, expert_noise=0.0, bc_weight=100.0, bc_q_normalize=True,
               twin_critics=True, target_noise=0.2, policy_delay=2, exploration_noise=0.1,
               max_episode_steps=150, shaping_potential=1.0, obs_joint_angles=True,
               obs_relative_pose=True, success_value_bonus=True, action_space="cartesian",
               fine_lateral_step=0.001)

# The levers of the reward-only presets. No expert: expert_fraction and bc_weight stay 0, so no
# expert action is computed, stored or learnt from, and starts come from geometry and inverse
# kinematics (the env's start_curriculum). The settings after start_curriculum make the task the
# same at every scale (benchmarks/LEVERS_CPU.md, session 10): action units that follow the error
# they correct, shaping that pays each halving of the error alike, and both agents seeing the
# whole relative pose (the position agent must know the alignment to hold its descent); without
# them no start blended towards the paper's pose was ever solved. The paper's start (θ = 0) is a
# wrist singularity: with the default damping a sideways or yaw step there spins joints 4 and 6
# against each other at the joint-step limit and moves the tip 2 mm instead of 10; damping 0.01
# keeps the tip moving. Past the paper's pose the actor settled into hovering above the entrance
# with tiny actions; r_vc = 300 and a penalty on saturated logits only (in place of one on every
# action) raised the success of the episodes from the paper's start over the last 60 of 240 chunks
# from 8% to 47% (five seeds' mean; LEVERS_CPU.md, session 11). The evaluated actor is a slow
# average of the online one (actor_average_rate): a horizon of 2,500 vector steps (50 chunks) on the
# CPU held where 1,250 let the last checkpoint slip in two seeds of four (LEVERS_CPU.md, session
# 12); at GPU scale the same number of gradient updates (16 per vector step instead of 4: 1/0.0015
# steps), unmeasured on a GPU. On the CPU the curriculum moves in half steps (0.025): with 0.05 one
# seed of five never got past difficulty 0.75, with 0.025 all five reached the paper's pose
# (LEVERS_CPU.md, end of session 12); the GPU's many more episodes per chunk keep 0.05.
# The CPU preset also steps as a controller would: one refinement pass of the damped-least-squares
# joint step (at damping 0.01 a 10 mm descent drifted 0.3 mm sideways, most of the 0.4 mm gap) and
# an axial unit that shrinks to the distance from a goal depth inside the bore (two full steps from
# the first rungs' starts ended on the bottom). With 32 envs per seed the learner met both as
# collisions on the first rungs, and two of three sets of three keys stayed 0 of 3 for 200 chunks;
# with them those keys learnt (LEVERS_CPU.md, session 32). Unmeasured on the GPU, so gpu_rl keeps
# the plain step.
_CPU_STEP = dict(cartesian_refinement=1, axial_step_per_error=1.0)
_RL = dict(twin_critics=True, target_noise=0.2, policy_delay=2, exploration_noise=0.1,
           exploration_noise_min=0.01, greedy_fraction=0.0625, n_step=3, max_episode_steps=300,
           reward_scale=0.01, success_reward=300.0, action_penalty=0.0, saturation_penalty=1.0,
           shaping_potential=10.0, shaping_orientation=1.0,
           shaping_target_depth=0.095, obs_joint_angles=True, obs_relative_pose=True,
           success_value_bonus=True, insertion_reward="increasing", action_space="cartesian",
           fine_lateral_step=0.0002, fine_rotation_step=0.0017453, obs_fine_position=0.001,
           obs_fine_angle=0.0087266, start_curriculum=True,
           rotation_step_per_error=0.5, lateral_step_per_error=0.5, obs_shared_relative_pose=True,
           shaping_lateral_scale=0.0002, shaping_angle_scale=0.0017453, cartesian_damping=0.01)


PRESETS: dict[str, Preset] = {
    "paper": Preset(
        "Table 3: γ 0.99, actor lr 1e-4, critic lr 1e-3, τ 0.01, batch 64, 15000 episodes.",
        {}),
    "gpu": Preset(
        "thousands of envs on one GPU: 4096 envs, batch 4096, 16 updates per vector step.",
        _GPU_SCALE),
    "cpu": Preset(
        "tiny, unguided: kinematic toy env with a start near the hole (50-step episodes, shaping, "
        "joint angles observed, TD3 tricks), 16 envs, small nets; its return rises but its "
        "success stays near 0.",
        _CPU),
    "cpu_guided": Preset(
        "kinematic toy (with rigid walls) from the paper's start pose with expert guidance (a "
        "quarter of the envs run the scripted expert, behaviour cloning toward its labels on "
        "every state), Cartesian actions (1 mm sideways near the hole), joint angles and "
        "hole-frame pose observed, shaping, success value bonus, TD3 tricks; CPU-sized.",
        {**_CPU_SMALL, "num_envs": 16, "total_episodes": 1000, **_GUIDED}),
    "gpu_guided": Preset(
        "the guided levers of cpu_guided on the mjx env at GPU scale: 4096 envs, batch 4096, 16 "
        "updates per vector step.",
        {**_GPU_SCALE, "actor_lr": 1e-3, "total_episodes": 200_000, **_GUIDED}),
    "cpu_rl": Preset(
        "reward only, no scripted expert anywhere: kinematic toy, a start-state curriculum from "
        "inside the bore out to the paper's start pose (inverse kinematics, difficulty raised "
        "with the success rate), Cartesian actions whose units follow the error (along the axis "
        "too, and with a refined joint step), hole-frame pose "
        "observed by both agents, log-scale shaping towards the assembled pose, r_vc 300 with the "
        "success value bonus, a penalty on saturated actor logits, TD3 tricks, and a slow average "
        "of the actor's weights as the evaluated actor; CPU-sized.",
        {**_CPU_SMALL, "num_envs": 32, "total_episodes": 20_000, **_RL, **_CPU_STEP,
         "actor_average_rate": 0.0004, "curriculum_step": 0.025}),
    "gpu_rl": Preset(
        "the levers of cpu_rl on the mjx env at GPU scale: 4096 envs, batch 4096, 16 updates per "
        "vector step.",
        {**_GPU_SCALE, "actor_lr": 1e-3, "total_episodes": 20_000_000, **_RL, **RANDOMIZED_HOLE,
         "actor_average_rate": 0.0015}),
}
"""Each named preset: its description (``train.py --help``) and the settings it changes from
``TrainConfig()``, by setting name."""

# What ``python train.py`` runs with no --preset: the one place that names it. Each budget makes
# that first run end, within minutes, with an actor that assembles, and noise-free envs report that
# honestly while it trains (greedy_success_rate); both are flags like any other, shown in
# train.py's start-up line.
#
# Without a GPU: the guided CPU preset (the reward-only cpu_rl takes 30 min or more of a 2-core CPU
# to reach the paper's start: 42-122 chunks of 9-15 s, 11 of 12 seed runs in 200 chunks;
# benchmarks/LEVERS_CPU.md, session 32).
DEFAULT_CPU_PRESET = "cpu_guided"
DEFAULT_CPU_OVERRIDES: dict[str, Any] = {"total_episodes": 400, "greedy_fraction": 0.125}
# Measured (benchmarks/LEVERS_CPU.md, "The default CPU run"): seeds 0, 1, 2.
DEFAULT_CPU_EXPECTED = ("expected on the kinematic toy: 100% noise-free success from chunk 5-12 on, "
                        "and 32/32 of eval.py's deterministic trials (seeds 0-2 measured)")
# With a GPU: reward only on MJX contact physics. Experiment 2's far corner (the untilted hole at
# y = 1.2-1.3 m) is not learnt once and kept: square seed 2's evaluated actor passed it at chunk 30,
# missed it at chunks 40 and 50 (20 and 238 of 256 MJX trials) and held it at 60, 70, 80 and 88;
# round seed 2's at 40, 45, 65 and 74; seed-2 runs stopped at 38-44 chunks failed it. 300,000
# episodes (66-76 chunks) ends those runs inside what held. Run at that budget, the no-flag command
# assembled 256/256 on MJX in each experiment for square seeds 0-2 and round seeds 0 and 2; round
# seed 1 held the corner at chunks 50-60 (toy) and lost it again by its end (236 of 256 on MJX at
# chunk 74). A checkpoint holds the whole learner state (1.25 GB with the 4 M replay), so the run
# saves every 100 chunks and at its end (benchmarks/RESULTS.md, sessions 26-28 and 31-35).
DEFAULT_GPU_PRESET = "gpu_rl"
DEFAULT_GPU_OVERRIDES: dict[str, Any] = {"total_episodes": 300_000, "checkpoint_every": 100}
DEFAULT_GPU_EXPECTED = ("measured with this command on one H200 or H100 (seeds 0-2 of each hole): "
                        ">= 90% noise-free success after 88-207 s of training; on MJX, 256 of "
                        "eval.py's trials per experiment, >= 95% in each of experiments 1-4 for 5 "
                        "of the 6 runs, round seed 1 92% in experiment 2 (collisions at its far "
                        "edge)")


def preset(name: str, **settings: Any) -> TrainConfig:
    """The preset ``name`` (``PRESETS``) with ``settings`` (any setting of the tree, by name)
    replacing its own."""
    if name not in PRESETS:
        raise ConfigError(f"preset must be one of {tuple(PRESETS)}, got {name!r}")
    return TrainConfig().replace(**{**PRESETS[name].settings, **settings})
