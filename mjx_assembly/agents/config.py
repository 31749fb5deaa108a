"""The update's own settings (``AgentConfig``): what ``agents.algorithms.make_model`` builds the
networks, optimizers and losses of DMDDPG, MADDPG or DDPG from. Defaults are the paper's
(Table 3, Sec 4.2.1) unless a docstring says otherwise.

How the trainer feeds the update (batch size, updates per step, n-step returns, reward scale,
exploration) is the run's (``train.config.TrainConfig``); the discount is the task's
(``EnvConfig.gamma``), which the batch's ``discount`` already carries.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

from mjx_assembly.configs import (ConfigError, check_bools, check_choices, check_non_negative,
                                  check_numbers, check_positive)


@dataclasses.dataclass(frozen=True)
class AgentConfig:
    """The actor-critic update of one learner."""

    algo: Literal["dmddpg", "maddpg", "ddpg"] = "dmddpg"
    """DMDDPG (Sec 3.3), MADDPG (Sec 2.1) or single-agent DDPG (Sec 4.3.1)."""

    # --- networks and optimization (Table 3, Sec 4.2.1) ---
    hidden_width: int = 256
    """Width of the two hidden layers of every actor and critic (3 dense layers each; the paper
    gives no width)."""

    critic_layer_norm: bool = False
    """Layer normalization after each hidden layer of every critic (not in the paper). It bounds
    the features a critic's TD targets feed back into, the usual remedy when many updates per
    env step let off-policy Q estimates drift (Ball et al. 2023, Nauman et al. 2024)."""

    actor_lr: float = 1e-4
    """Adam learning rate of the actors α^π (Table 3)."""

    actor_lr_decay_updates: int = 0
    """Decay the actors' learning rate linearly to ``actor_lr_end_fraction`` of ``actor_lr`` over
    this many gradient updates (critic updates, as ``bc_anneal_steps`` counts them), starting after
    ``actor_lr_decay_begin``; 0 keeps it constant (paper). Not in the paper: a late, small step size
    keeps an actor that has learnt a task from drifting off it while the critics keep moving."""

    actor_lr_decay_begin: int = 0
    """Gradient updates at the full ``actor_lr`` before the decay starts."""

    actor_lr_end_fraction: float = 0.1
    """The actors' learning rate after the decay, as a fraction of ``actor_lr`` (in (0, 1])."""

    critic_lr: float = 1e-3
    """Adam learning rate of all critics α^Q (Table 3)."""

    tau: float = 0.01
    """Soft target update rate τ (Table 3)."""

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

    # --- optional TD3 (off in the paper preset) ---
    twin_critics: bool = False
    """Two critics of each kind, bootstrapping from the min of their targets (TD3)."""

    target_noise: float = 0.0
    """Std of the target policy smoothing noise (TD3: 0.2); 0 disables."""

    target_noise_clip: float = 0.5
    """Clip of the target smoothing noise."""

    policy_delay: int = 1
    """Update actors and targets every this many critic updates (TD3: 2)."""

    # --- behaviour cloning toward the scripted expert (not in the paper; off in the paper preset) ---
    bc_weight: float = 0.0
    """Weight of the behaviour-cloning term mean ||π(o) − a*||² in the actor loss, a* the expert's
    action stored with every transition (learner envs' too: DAgger-like labels on the learner's own
    states). 0 disables it, and then no labels are computed or stored unless ``expert_fraction``
    > 0."""

    bc_anneal_steps: int = 0
    """Anneal the BC weight linearly to 0 over this many gradient updates, handing the actor over to
    the critics; 0 keeps it constant."""

    bc_q_filter: bool = False
    """Clone only where the global critic rates the expert's action above the actor's,
    Q(S, a*) > Q(S, π(o)) (Nair et al. 2018), so the actor may outgrow a worse teacher."""

    bc_q_normalize: bool = False
    """Divide the critic terms of the actor loss by their own magnitude (TD3+BC, Fujimoto & Gu
    2021), so that ``bc_weight`` is a ratio that does not depend on the scale of the returns."""

    def __post_init__(self) -> None:
        check_numbers(self)
        check_bools(self)
        check_choices(self)
        for name in ("hidden_width", "policy_delay"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name} must be an integer >= 1, got {getattr(self, name)!r}")
        if not 0.0 < self.tau <= 1.0:
            raise ConfigError(f"tau must lie in (0, 1], got {self.tau}")
        check_positive(self, "actor_lr", "critic_lr")
        check_non_negative(self, "max_grad_norm", "target_noise", "target_noise_clip",
                           "local_critic_weight", "action_penalty", "saturation_penalty", "bc_weight")
        for name in ("bc_anneal_steps", "actor_lr_decay_updates", "actor_lr_decay_begin"):
            if getattr(self, name) < 0:
                raise ConfigError(f"{name} must be an integer >= 0, got {getattr(self, name)!r}")
        if not 0.0 < self.actor_lr_end_fraction <= 1.0:
            raise ConfigError(f"actor_lr_end_fraction must lie in (0, 1], got {self.actor_lr_end_fraction}")

    def replace(self, **changes) -> "AgentConfig":
        return dataclasses.replace(self, **changes)
