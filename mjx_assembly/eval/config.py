"""How an evaluation runs (``EvalConfig``) and the env it runs on (``eval_env_config``)."""

from __future__ import annotations

import dataclasses

from mjx_assembly.configs import ConfigError
from mjx_assembly.env.config import EnvConfig, experiment_config


class EvalError(Exception):
    """A user-facing evaluation problem (missing or incompatible checkpoint, bad option): one line."""


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    """How an evaluation runs. Defaults follow Sec 4.4 (500 trials per task)."""

    trials: int = 500
    """Parallel trials (first episodes of independent envs) per policy, task and experiment."""

    max_steps: int | None = None
    """Step limit of a trial; None: the env's ``max_episode_steps``. A trial still running at the
    limit counts as a timeout."""

    seed: int = 0
    """PRNG seed of the trials' resets (hole poses, start noise). The same seed gives every policy
    the same hole poses, so columns of one table are compared on identical trials."""

    chunk_steps: int = 25
    """Env steps per jitted scan; the host checks between scans whether every trial is done."""

    batch_trials: int | None = None
    """Trials per device batch (bounds memory for huge trial counts); None: all at once."""

    paper_conditions: bool = True
    """Evaluate at the paper's test conditions whatever the run trained on: start pose θ = 0 with
    no start noise, and no tilt/yaw randomization beyond the experiment's own (Sec 5.3). A
    start-pose curriculum or wider randomization used in training would otherwise leak into the
    test."""

    def __post_init__(self) -> None:
        for name in ("trials", "chunk_steps"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ConfigError(f"{name} must be an integer >= 1, got {value!r}")
        for name in ("max_steps", "batch_trials"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, int) or value < 1):
                raise ConfigError(f"{name} must be None or an integer >= 1, got {value!r}")


def eval_env_config(base: EnvConfig, experiment: int, task: str | None = None,
                    paper_conditions: bool = True) -> EnvConfig:
    """The env config of one evaluation: ``base`` (a run's training env) at experiment ``experiment``.

    Everything that shapes the observation or the reward (obs extras, tolerances, shaping) stays as
    the run trained; only the hole pose follows the experiment of Sec 5.3.
    """
    config = base.replace(task=task) if task is not None else base
    # The start-state curriculum is a training device: every evaluation starts where the paper's do.
    config = config.without_curriculum()
    if paper_conditions:
        defaults = EnvConfig()
        config = config.replace(start_qpos=defaults.start_qpos, start_noise=0.0,
                                hole_tilt_range=0.0, hole_yaw_range=0.0, hole_height_range=0.0,
                                hole_tilt_axis_range=0.0, hole_pos=defaults.hole_pos,
                                # The paper's tests know the hole exactly and read a clean sensor.
                                **{f: getattr(defaults, f) for f in NOMINAL_FIELDS})
    return experiment_config(experiment, config)


NOMINAL_FIELDS = ("hole_lateral_error", "hole_axial_error", "hole_tilt_error", "hole_yaw_error",
                  "pose_error_distribution", "ft_noise_force", "ft_noise_torque", "friction_range",
                  "servo_gain_range")
"""Uncertainty a run may train with that the paper's test conditions leave out (eval.py's
``--pose-error-mm`` / ``--pose-error-deg`` / ``--env`` put it back on purpose)."""
