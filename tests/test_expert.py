"""The scripted expert solves both holes in all four experiments; a misaligned one cannot."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_assembly import experiment_config, make_env
from mjx_assembly.env.expert import ExpertConfig, make_expert

PER_EXPERIMENT = 2
STEPS = 110


def _holes(env, n_per_experiment, seed=0):
    """Hole poses from each of the four experiments' samplers (one compiled env serves them all)."""
    poses = []
    for e in (1, 2, 3, 4):
        sampler = make_env(experiment_config(e, env.config), backend="kinematic")
        keys = jax.random.split(jax.random.PRNGKey(seed + e), n_per_experiment)
        poses.append(jax.vmap(sampler.sample_hole)(keys))
    return jax.tree.map(lambda *x: jnp.concatenate(x), *poses)


def rollout_first_episodes(env, policy, hole_pos, hole_quat, steps):
    n = hole_pos.shape[0]

    @jax.jit
    def run(key):
        state = jax.vmap(env.reset_with_hole)(jax.random.split(key, n), hole_pos, hole_quat)

        def body(carry, _):
            state, alive = carry
            nxt = jax.vmap(env.step)(state, jax.vmap(policy)(state))
            ended = nxt.done * alive
            out = {k: nxt.metrics[k] * ended for k in ("success", "collision", "out_of_workspace", "nan")}
            out["length"] = nxt.metrics["episode_length"] * ended
            out["ended"] = ended
            return (nxt, alive * (1 - nxt.done)), out

        _, out = jax.lax.scan(body, (state, jnp.ones(n)), None, length=steps)
        return jax.tree.map(lambda x: x.sum(0), out)

    return jax.tree.map(np.asarray, run(jax.random.PRNGKey(0)))


@pytest.mark.slow
@pytest.mark.parametrize("task", ["square", "round"])
def test_expert_assembles_all_four_experiments(task):
    env = make_env(task=task)
    hole_pos, hole_quat = _holes(env, PER_EXPERIMENT)
    out = rollout_first_episodes(env, make_expert(env), hole_pos, hole_quat, STEPS)
    assert out["ended"].min() == 1.0
    assert out["success"].mean() >= 0.99, out
    assert out["collision"].sum() == 0 and out["nan"].sum() == 0
    assert out["length"].max() * env.config.control_dt < 20.0  # seconds per assembly


@pytest.mark.slow
@pytest.mark.parametrize("bias", [dict(position_bias=(0.002, 0.0)), dict(angle_bias=math.radians(2.0))],
                         ids=["2mm", "2deg"])
def test_misaligned_expert_cannot_insert(bias):
    env = make_env(task="square")
    hole_pos, hole_quat = _holes(env, 1)
    out = rollout_first_episodes(env, make_expert(env, ExpertConfig(**bias)), hole_pos[:2], hole_quat[:2],
                                 STEPS)
    assert out["success"].sum() == 0
    # It either trips the force/torque-rate test or jams and runs out of steps.
    assert (out["collision"] + (1 - out["ended"])).min() >= 1.0, out
