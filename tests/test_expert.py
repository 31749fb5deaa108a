"""The scripted expert solves both holes in all four experiments; a misaligned one cannot.

The rollouts are eval.py's own: one compiled MJX rollout per task serves the four experiments,
whose hole poses are inputs, and the misaligned experts (their biases and the step limit are
inputs too: the persistent compilation cache hands them the square hole's program)."""

import math

import pytest

from mjx_assembly import experiment_config, make_env
from mjx_assembly.env.expert import ExpertConfig, make_expert_apply
from mjx_assembly.eval.config import EvalConfig
from mjx_assembly.eval.rollout import StatePolicy, compile_rollout, evaluate_policy
from mjx_assembly.eval.statistics import summarize

PER_EXPERIMENT = 1


def _first_episodes(env, policy, experiments=(1, 2, 3, 4), trials=PER_EXPERIMENT, max_steps=None):
    """Per experiment, the records of ``trials`` first episodes of ``policy`` on ``env`` with that
    experiment's hole poses (drawn by a kinematic env of the same settings: no second MJX model)."""
    config = EvalConfig(trials=trials, max_steps=max_steps)
    compiled = compile_rollout(env, policy, config)
    return {e: evaluate_policy(env, policy, config, compiled=compiled,
                               hole_env=make_env(experiment_config(e, env.config), backend="kinematic"))
            for e in experiments}


@pytest.mark.slow
@pytest.mark.parametrize("task", ["square", "round"])
def test_expert_assembles_all_four_experiments(task):
    env = make_env(task=task)
    for e, records in _first_episodes(env, StatePolicy(*make_expert_apply(env))).items():
        assert records["success"].all(), (e, records)
        assert not (records["collision"].any() or records["nan"].any()), (e, records)
        assert (records["length"] * env.config.control_dt < 20.0).all(), (e, records["length"])
        if e == 1 and task == "square":  # the kinematic eval's 64-93 steps hold on contact physics
            assert 6.0 <= summarize(records, env.config.control_dt)["time_per_assembly_s"] <= 9.5


@pytest.mark.slow
@pytest.mark.parametrize("bias", [dict(position_bias=(0.002, 0.0)), dict(angle_bias=math.radians(2.0))],
                         ids=["2mm", "2deg"])
def test_misaligned_expert_cannot_insert(bias):
    env = make_env(task="square")
    expert = StatePolicy(*make_expert_apply(env, ExpertConfig(**bias)))
    for records in _first_episodes(env, expert, experiments=(1, 2), trials=1, max_steps=110).values():
        assert not records["success"].any(), records
        # It either trips the force/torque-rate test or jams and runs out of steps.
        assert (records["collision"] | records["timeout"]).all(), records
