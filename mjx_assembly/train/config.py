"""The run configuration (``TrainConfig``) and its named presets.

A preset is the paper's settings (Table 3) or a measured recipe; every lever's reason is in the
docstring of its field and in benchmarks/LEVERS_CPU.md.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Literal

from mjx_assembly.agents.algorithms import ALGORITHMS
from mjx_assembly.env.config import BACKENDS, TASKS, ConfigError, EnvConfig, check_numbers, experiment_config

PRESETS_DOC = {
    "paper": "Table 3: γ 0.99, actor lr 1e-4, critic lr 1e-3, τ 0.01, batch 64, 15000 episodes.",
    "gpu": "thousands of envs on one GPU: 4096 envs, batch 4096, 16 updates per vector step.",
    "cpu": "tiny, unguided: kinematic toy env with a start near the hole (50-step episodes, "
           "shaping, joint angles observed, TD3 tricks), 16 envs, small nets; its return rises "
           "but its success stays near 0.",
    "cpu_guided": "kinematic toy (with rigid walls) from the paper's start pose with expert guidance "
                  "(a quarter of the envs run the scripted expert, behaviour cloning toward its "
                  "labels on every state), Cartesian actions (1 mm sideways near the hole), joint "
                  "angles and hole-frame pose "
                  "observed, shaping, success value bonus, TD3 tricks; CPU-sized.",
    "gpu_guided": "the guided levers of cpu_guided on the mjx env at GPU scale: 4096 envs, batch "
                  "4096, 16 updates per vector step.",
    "cpu_rl": "reward only, no scripted expert anywhere: kinematic toy, a start-state curriculum "
              "from inside the bore out to the paper's start pose (inverse kinematics, difficulty "
              "raised with the success rate), Cartesian actions, hole-frame pose observed, shaping "
              "towards the assembled pose, success value bonus, TD3 tricks; CPU-sized.",
    "gpu_rl": "the levers of cpu_rl on the mjx env at GPU scale: 4096 envs, batch 4096, 16 updates "
              "per vector step.",
}

# The levers of the reward-only presets. No expert: expert_fraction and bc_weight stay 0, so no
# expert action is computed, stored or learnt from, and starts come from geometry and inverse
# kinematics (the env's start_curriculum).
_RL = dict(
    twin_critics=True, target_noise=0.2, policy_delay=2, exploration_noise=0.1,
    exploration_noise_min=0.01, greedy_fraction=0.0625, n_step=3, max_episode_steps=300,
    reward_scale=0.01, action_penalty=0.1,
    env_overrides=(("shaping_potential", 10.0), ("shaping_orientation", 1.0),
                   ("shaping_target_depth", 0.095),
                   ("obs_joint_angles", True), ("obs_relative_pose", True),
                   ("success_value_bonus", True), ("insertion_reward", "increasing"),
                   ("action_space", "cartesian"), ("fine_lateral_step", 0.0002),
                   ("fine_rotation_step", 0.0017453), ("obs_fine_position", 0.001),
                   ("obs_fine_angle", 0.0087266), ("start_curriculum", True)),
)

# What ``python train.py`` runs without a GPU: the one place that names it, so that a better CPU
# preset (e.g. a reward-only one) replaces it here. The budget makes that first run end, within a
# few minutes on a CPU, with an actor that assembles, and noise-free envs report that honestly while
# it trains (greedy_success_rate); both are flags like any other, shown in train.py's start-up line.
DEFAULT_CPU_PRESET = "cpu_guided"
DEFAULT_CPU_OVERRIDES: dict[str, Any] = {"total_episodes": 400, "greedy_fraction": 0.125}
# Measured (benchmarks/LEVERS_CPU.md, "The default CPU run"): seeds 0, 1, 2.
DEFAULT_CPU_EXPECTED = ("expected on the kinematic toy: 100% noise-free success from chunk 5-12 on, "
                        "and 32/32 of eval.py's deterministic trials (seeds 0-2 measured)")

# The levers the guided presets share (benchmarks/LEVERS_CPU.md measures each of them).
# Cartesian actions are what made the learned actor precise enough to insert (0/32 deterministic
# successes with joint actions, 32/32 with Cartesian ones, same budget; LEVERS_CPU.md, runs E-H).
# 1 mm sideways units near the hole took the same three seeds from 0/3 to 3/3 on the toy at 60 and
# at 120 chunks (LEVERS_CPU.md, "Finer sideways action units").
_GUIDED = dict(
    expert_fraction=0.25, expert_noise=0.0, bc_weight=100.0, bc_q_normalize=True,
    twin_critics=True, target_noise=0.2, policy_delay=2, exploration_noise=0.1,
    max_episode_steps=150,
    env_overrides=(("shaping_potential", 1.0), ("obs_joint_angles", True),
                   ("obs_relative_pose", True), ("success_value_bonus", True),
                   ("action_space", "cartesian"), ("fine_lateral_step", 0.001)),
)


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One training run. Defaults are the paper preset (Table 3) unless a docstring says otherwise."""

    # --- what to train ---
    algo: Literal["dmddpg", "maddpg", "ddpg"] = "dmddpg"
    """DMDDPG (Sec 3.3), MADDPG (Sec 2.1) or single-agent DDPG (Sec 4.3.1)."""

    task: Literal["square", "round"] = "square"
    """Which hole (Sec 4.2.2)."""

    backend: Literal["mjx", "kinematic"] = "mjx"
    """Env physics: 'mjx' contact physics, or the 'kinematic' toy (no contact)."""

    experiment: Literal[1, 2, 3, 4] = 1
    """Hole-pose randomization of Sec 5.3: 1 fixed, 2 position varied, 3 tilted 45°, 4 both."""

    max_episode_steps: int = 1000
    """Env step limit per episode (truncation, bootstrapped)."""

    env_overrides: tuple[tuple[str, Any], ...] = ()
    """Extra ``EnvConfig`` fields as (name, value) pairs, applied after the experiment's settings."""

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

    # --- networks and optimization (Table 3, Sec 4.2.1) ---
    hidden_width: int = 256
    """Width of the two hidden layers of every actor and critic (3 dense layers each; the paper
    gives no width)."""

    critic_layer_norm: bool = False
    """Layer normalization after each hidden layer of every critic (not in the paper). It bounds
    the features a critic's TD targets feed back into, the usual remedy when many updates per
    env step let off-policy Q estimates drift (Ball et al. 2023, Nauman et al. 2024)."""

    gamma: float = 0.99
    """Discount γ (Table 3); also passed to the env's potential-based shaping."""

    actor_lr: float = 1e-4
    """Adam learning rate of the actors α^π (Table 3)."""

    critic_lr: float = 1e-3
    """Adam learning rate of all critics α^Q (Table 3)."""

    tau: float = 0.01
    """Soft target update rate τ (Table 3)."""

    batch_size: int = 64
    """Transitions per gradient update (Table 3: 64)."""

    updates_per_step: int = 4
    """Gradient updates per vector step (all envs stepping once). Not in the paper (one env, one
    update per step); with 64 envs, 4 updates of 64 give one sampled transition per new one."""

    reward_scale: float = 1.0
    """Multiplies the global and local rewards before the critics see them (1: paper). The task's
    returns span -100 (collision) to several hundred (success with its value bonus); the critics fit
    targets of order one faster and their gradients do not swamp the actors'."""

    action_penalty: float = 0.0
    """Weight of mean ||π(o)||² in the actor loss (0: paper). Keeps the tanh actor out of
    saturation where the critic's extrapolation points past ±1."""

    saturation_penalty: float = 0.0
    """Weight of mean Σ max(|z| − 1.5, 0)² in the actor loss, z the actor's logits before its tanh
    (0: off). Unlike ``action_penalty`` it leaves actions up to ±0.9 free, so it does not slow the
    approach, and it still pulls back an actor whose tanh has saturated."""

    max_grad_norm: float = 0.0
    """Clip gradients to this global norm; 0 disables (paper)."""

    local_critic_weight: float = 1.0
    """Weight of the local-critic path in the DMDDPG actor loss (Eq 16 adds them: 1)."""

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

    # --- optional TD3 / n-step (off in the paper preset) ---
    twin_critics: bool = False
    """Two critics of each kind, bootstrapping from the min of their targets (TD3)."""

    target_noise: float = 0.0
    """Std of the target policy smoothing noise (TD3: 0.2); 0 disables."""

    target_noise_clip: float = 0.5
    """Clip of the target smoothing noise."""

    policy_delay: int = 1
    """Update actors and targets every this many critic updates (TD3: 2)."""

    n_step: int = 1
    """Length of the n-step return sum (1: the paper's one-step targets)."""

    # --- expert guidance (not in the paper; off in the paper preset) ---
    expert_fraction: float = 0.0
    """Share of the envs (the first round(f·num_envs)) that act with the scripted expert
    (``expert.make_expert``) plus ``expert_noise`` instead of the actor, from the first step on, so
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

    bc_weight: float = 0.0
    """Weight of the behaviour-cloning term mean ||π(o) − a*||² in the actor loss, a* the expert's
    action stored with every transition (learner envs' too: DAgger-like labels on the learner's own
    states). 0 disables it, and then no labels are computed or stored unless expert_fraction > 0."""

    bc_anneal_steps: int = 0
    """Anneal the BC weight linearly to 0 over this many gradient updates, handing the actor over to
    the critics; 0 keeps it constant."""

    bc_q_filter: bool = False
    """Clone only where the global critic rates the expert's action above the actor's,
    Q(S, a*) > Q(S, π(o)) (Nair et al. 2018), so the actor may outgrow a worse teacher."""

    bc_q_normalize: bool = False
    """Divide the critic terms of the actor loss by their own magnitude (TD3+BC, Fujimoto & Gu
    2021), so that ``bc_weight`` is a ratio that does not depend on the scale of the returns."""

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

    def __post_init__(self) -> None:
        def fail(msg: str) -> None:
            raise ConfigError(msg)

        check_numbers(self)
        if self.algo not in ALGORITHMS:
            fail(f"algo must be one of {tuple(ALGORITHMS)}, got {self.algo!r}")
        if self.task not in TASKS:
            fail(f"task must be one of {TASKS}, got {self.task!r}")
        if self.backend not in BACKENDS:
            fail(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.experiment not in (1, 2, 3, 4):
            fail(f"experiment must be 1, 2, 3 or 4, got {self.experiment}")
        for name in ("max_episode_steps", "num_envs", "total_episodes", "num_seeds", "hidden_width",
                     "batch_size", "updates_per_step", "policy_delay", "n_step", "steps_per_chunk",
                     "checkpoint_every", "keep_checkpoints", "replay_capacity", "curriculum_min_episodes"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                fail(f"{name} must be an integer >= 1, got {value!r}")
        if self.warmup_steps < 0:
            fail(f"warmup_steps must be >= 0, got {self.warmup_steps}")
        if not 0.0 <= self.gamma <= 1.0:
            fail(f"gamma must lie in [0, 1], got {self.gamma}")
        if not 0.0 < self.tau <= 1.0:
            fail(f"tau must lie in (0, 1], got {self.tau}")
        for name in ("actor_lr", "critic_lr", "reward_scale"):
            if not getattr(self, name) > 0:
                fail(f"{name} must be > 0, got {getattr(self, name)}")
        for name in ("max_grad_norm", "exploration_noise", "target_noise", "target_noise_clip",
                     "local_critic_weight", "action_penalty", "saturation_penalty"):
            if getattr(self, name) < 0:
                fail(f"{name} must be >= 0, got {getattr(self, name)}")
        if not 0.0 <= self.exploration_noise_min <= self.exploration_noise:
            fail(f"exploration_noise_min must lie in [0, exploration_noise = {self.exploration_noise}], "
                 f"got {self.exploration_noise_min}")
        if not 0.0 <= self.ou_theta <= 1.0:
            fail(f"ou_theta must lie in [0, 1], got {self.ou_theta}")
        if self.noise_type not in ("gaussian", "ou"):
            fail(f"noise_type must be 'gaussian' or 'ou', got {self.noise_type!r}")
        for name in ("expert_noise", "bc_weight"):
            if getattr(self, name) < 0:
                fail(f"{name} must be >= 0, got {getattr(self, name)}")
        for name in ("expert_align_position", "expert_align_angle"):
            if not getattr(self, name) > 0:
                fail(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0.0 <= self.expert_fraction <= 1.0:
            fail(f"expert_fraction must lie in [0, 1], got {self.expert_fraction}")
        if not 0.0 <= self.greedy_fraction < 1.0:
            fail(f"greedy_fraction must lie in [0, 1), got {self.greedy_fraction}")
        if self.num_expert_envs + self.num_greedy_envs > self.num_envs:
            fail(f"expert_fraction {self.expert_fraction} and greedy_fraction {self.greedy_fraction} "
                 f"leave no room in {self.num_envs} envs ({self.num_expert_envs} expert + "
                 f"{self.num_greedy_envs} greedy)")
        if not isinstance(self.bc_anneal_steps, int) or self.bc_anneal_steps < 0:
            fail(f"bc_anneal_steps must be an integer >= 0, got {self.bc_anneal_steps!r}")
        if not 0.0 <= self.curriculum_step <= 1.0:
            fail(f"curriculum_step must lie in [0, 1], got {self.curriculum_step}")
        if not 0.0 <= self.curriculum_demote <= self.curriculum_promote <= 1.0:
            fail(f"curriculum_demote ({self.curriculum_demote}) and curriculum_promote "
                 f"({self.curriculum_promote}) must satisfy 0 <= demote <= promote <= 1")
        if self.replay_slots < self.n_step + 1:
            fail("replay_capacity must hold more than n_step vector steps")
        self.env_config()  # validates the env fields (raises ConfigError naming the field)

    # --- derived ---
    @property
    def replay_slots(self) -> int:
        """Ring-buffer slots T: one per vector step."""
        return max(-(-self.replay_capacity // self.num_envs), 2)

    @property
    def uses_expert(self) -> bool:
        """The scripted expert runs in this config (acting in some envs, or labelling for BC)."""
        return self.expert_fraction > 0 or self.bc_weight > 0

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

    def env_config(self) -> EnvConfig:
        """The EnvConfig of this run: task, backend, step limit, the experiment's hole pose, overrides."""
        names = {f.name for f in dataclasses.fields(EnvConfig)}
        for key, _ in self.env_overrides:
            if key not in names:
                raise ConfigError(f"env override {key!r} is not an EnvConfig field")
        base = EnvConfig(task=self.task, backend=self.backend, max_episode_steps=self.max_episode_steps,
                         gamma=self.gamma)
        return experiment_config(self.experiment, base).replace(**dict(self.env_overrides))

    def replace(self, **changes) -> "TrainConfig":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["env_overrides"] = {k: v for k, v in self.env_overrides}
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "TrainConfig":
        d = dict(d)
        overrides = d.get("env_overrides", {})
        if isinstance(overrides, dict):
            overrides = overrides.items()
        d["env_overrides"] = tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in overrides)
        return cls(**d)


def preset(name: str, **overrides) -> TrainConfig:
    """A named preset with overrides: 'paper' (Table 3), 'gpu' (thousands of envs), 'cpu' (tiny), or
    the expert-guided 'cpu_guided' / 'gpu_guided' (not the paper's method: see ``PRESETS_DOC``)."""
    if name == "paper":
        base = TrainConfig()
    elif name == "gpu":
        # Not the paper's: batch 64 cannot keep up with 4096 envs. One update of 4096 per 256 new
        # transitions (16 updates per vector step of 4096).
        base = TrainConfig(num_envs=4096, batch_size=4096, updates_per_step=16,
                           replay_capacity=4_000_000, warmup_steps=100_000, steps_per_chunk=50)
    elif name == "cpu":
        # The kinematic toy with a start near the hole, short episodes and shaping toward the hole,
        # so that a CPU run shows learning within minutes. Not the paper's task difficulty.
        # TD3's twin critics and target smoothing keep the small critics from overestimating
        # (without them Q drifted far above the returns in this setting); joint angles in the
        # observations (not in the paper's S) made all three algorithms learn more reliably.
        base = TrainConfig(backend="kinematic", num_envs=16, hidden_width=64, total_episodes=2500,
                           max_episode_steps=50, batch_size=128, updates_per_step=2,
                           actor_lr=1e-3, replay_capacity=50_000, warmup_steps=1000,
                           exploration_noise=0.2, steps_per_chunk=50, checkpoint_every=10,
                           twin_critics=True, target_noise=0.2, policy_delay=2,
                           env_overrides=(("shaping_potential", 1.0), ("obs_joint_angles", True)))
    elif name == "cpu_guided":
        # The paper's start pose and success test (1 mm / 1°), which no unguided learner here
        # ever solved; 150-step episodes (the expert needs 64-93 steps).
        base = TrainConfig(backend="kinematic", num_envs=16, hidden_width=128, total_episodes=1000,
                           batch_size=256, updates_per_step=4, actor_lr=1e-3, replay_capacity=100_000,
                           warmup_steps=1000, steps_per_chunk=50, checkpoint_every=10, **_GUIDED)
    elif name == "cpu_rl":
        base = TrainConfig(backend="kinematic", num_envs=32, hidden_width=128, total_episodes=20_000,
                           batch_size=256, updates_per_step=4, actor_lr=1e-3, replay_capacity=100_000,
                           warmup_steps=1000, steps_per_chunk=50, checkpoint_every=10, **_RL)
    elif name == "gpu_rl":
        # The hole pose drawn per episode as the randomized guided runs were trained (position
        # ±0.1 m, tilt uniform in [-7.5°, 47.5°]): one policy for all four experiments of Sec 5.3.
        rl = dict(_RL, env_overrides=_RL["env_overrides"] + (("hole_tilt", 0.34906585),
                                                             ("hole_tilt_range", 0.47996554)))
        base = TrainConfig(num_envs=4096, batch_size=4096, updates_per_step=16, actor_lr=1e-3,
                           replay_capacity=4_000_000, warmup_steps=100_000, steps_per_chunk=50,
                           total_episodes=20_000_000, experiment=4, **rl)
    elif name == "gpu_guided":
        base = TrainConfig(num_envs=4096, batch_size=4096, updates_per_step=16, actor_lr=1e-3,
                           replay_capacity=4_000_000, warmup_steps=100_000, steps_per_chunk=50,
                           total_episodes=200_000, **_GUIDED)
    else:
        raise ConfigError(f"preset must be one of {tuple(PRESETS_DOC)}, got {name!r}")
    if "env_overrides" in overrides:
        # --env adds to the preset's env settings (later wins) rather than replacing them.
        merged = dict(base.env_overrides)
        merged.update(dict(overrides["env_overrides"]))
        overrides = {**overrides, "env_overrides": tuple(merged.items())}
    return base.replace(**overrides) if overrides else base
