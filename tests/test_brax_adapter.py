"""The brax PPO peer's adapter (benchmarks/brax_ppo.py) against the env it wraps and the trainer's
curriculum rule. The adapter needs no brax; the end-to-end run at the bottom does, and is skipped
without the ``ppo`` extra."""

from __future__ import annotations

import json
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_assembly.env.assembly import make_env
from mjx_assembly.train.config import preset
from mjx_assembly.train.trainer import next_difficulty
from repo_scripts import load_script

NUM_ENVS, STEPS = 8, 7
# brax_ppo.py at the size of a CPU test: few envs, one-layer nets of 16.
TINY_PPO = ["--preset", "cpu_rl", "--num-envs", "16", "--num-eval-envs", "8", "--batch-size", "32",
            "--num-minibatches", "2", "--unroll-length", "5", "--policy-layers", "16",
            "--value-layers", "16"]


def _load_script():
    return load_script("benchmarks/brax_ppo.py")


@pytest.fixture(scope="module")
def rollouts():
    """The same keys and actions through the adapter and through the env's own vmapped step."""
    script = _load_script()
    # Short episodes and chunks, so that both end inside a few steps. Random actions succeed in
    # none of them: a promote threshold of 0 raises the difficulty at every chunk with one finished
    # episode, so every move shows.
    config = preset("cpu_rl", max_episode_steps=3, steps_per_chunk=3, curriculum_step=0.25,
                    curriculum_min_episodes=1, curriculum_promote=0.0, curriculum_demote=0.0)
    env = make_env(config.env)
    batched = script.Batched(script.Single(env), config)
    keys = jax.random.split(jax.random.PRNGKey(3), NUM_ENVS)
    actions = jax.random.uniform(jax.random.PRNGKey(4), (STEPS, NUM_ENVS, 6), minval=-1, maxval=1)

    def adapter(keys, actions):
        return jax.lax.scan(lambda s, a: (batched.step(s, a),) * 2, batched.reset(keys), actions)[1]

    def reference(keys, actions):
        # What the trainer does: the env's own steps, and the difficulty moved after each chunk.
        reset = jax.jit(jax.vmap(lambda k: env.reset_with_hole(*env.reset_inputs(k),
                                                               difficulty=jnp.float32(0.0))))
        step = jax.jit(jax.vmap(env.step))
        state = reset(keys)
        out, finished, successes = [], 0.0, 0.0
        for t, a in enumerate(actions):
            state = step(state, a)
            ended = state.done * (1 - state.metrics["paper_start"])
            finished += jnp.sum(ended)
            successes += jnp.sum(ended * state.metrics["success"])
            if (t + 1) % config.steps_per_chunk == 0:
                moved = next_difficulty(state.info["difficulty"], finished, successes, config)
                state = state.replace(info={**state.info, "difficulty": moved})
                finished = successes = 0.0
            out.append(state)
        return out

    return config, jax.jit(adapter)(keys, actions), reference(keys, actions)


def test_adapter_steps_the_env_as_it_is(rollouts):
    _, ours, ref = rollouts
    for t, r in enumerate(ref):
        np.testing.assert_array_equal(ours.obs[t], r.obs)
        np.testing.assert_array_equal(ours.reward[t], r.reward)
        np.testing.assert_array_equal(ours.done[t], r.done)
        # brax's value targets stop at a time limit only where the env says it truncated.
        np.testing.assert_array_equal(ours.info["truncation"][t], r.info["truncated"])
        np.testing.assert_array_equal(ours.info["episode_done"][t], r.done)
        np.testing.assert_array_equal(ours.info["steps"][t], r.metrics["episode_length"])
        np.testing.assert_array_equal(ours.info["episode_metrics"]["success"][t], r.metrics["success"])
    assert float(np.sum(np.stack([r.done for r in ref]))) > 0  # episodes did end


def test_adapter_moves_the_curriculum_by_the_trainers_rule(rollouts):
    _, ours, ref = rollouts
    for t, r in enumerate(ref):
        np.testing.assert_array_equal(ours.info["difficulty"][t], r.info["difficulty"], err_msg=f"step {t}")
    assert float(np.max(ours.info["difficulty"])) > 0  # the rule did move it


def test_next_difficulty_promotes_holds_and_demotes():
    config = preset("cpu_rl")  # promote at 75%, demote below 50%
    move = lambda d, n, s: float(next_difficulty(jnp.float32(d), jnp.float32(n), jnp.float32(s), config))
    step, low = config.curriculum_step, config.curriculum_min_episodes
    assert move(0.5, low, low) == pytest.approx(0.5 + step)
    assert move(0.5, low, round(low * 0.6)) == pytest.approx(0.5)  # between demote and promote
    assert move(0.5, low, 0) == pytest.approx(0.5 - step)
    assert move(0.5, low - 1, 0) == pytest.approx(0.5)  # too few episodes to judge
    assert move(1.0, low, low) == 1.0 and move(0.0, low, 0) == 0.0


def test_ppo_trains_and_evaluates_end_to_end(tmp_path):
    pytest.importorskip("brax")
    script = _load_script()
    out = str(tmp_path / "ppo")
    rc = script.main([*TINY_PPO, "--eval-every", "2000", "--max-steps", "2000",
                      "--eval-backend", "kinematic", "--experiments", "1", "--trials", "4",
                      "--out", out])
    assert rc == 0
    with open(os.path.join(out, "result.json")) as f:
        result = json.load(f)
    assert result["eval"]["1"]["trials"] == 4 and result["env_steps"] >= 2000


def test_ppo_budget_shorter_than_the_compile_still_trains_one_epoch(tmp_path):
    """``--seconds`` shorter than the compile stops at the first evaluation after an update, not at
    the one before it (which has no policy to save), and ``--trials 0`` skips the evaluation: the
    run for brax's training rate alone."""
    pytest.importorskip("brax")
    script = _load_script()
    out = str(tmp_path / "ppo_rate")
    rc = script.main([*TINY_PPO, "--eval-every", "1000", "--seconds", "0", "--trials", "0",
                      "--out", out])
    assert rc == 0
    with open(os.path.join(out, "result.json")) as f:
        result = json.load(f)
    assert result["stopped_by"] == "seconds" and result["env_steps"] > 0 and result["eval"] == {}
    with open(os.path.join(out, "progress.jsonl")) as f:
        rows = [json.loads(line) for line in f]
    assert any("training/sps" in r for r in rows if r["env_steps"] > 0)
    assert os.path.exists(os.path.join(out, "params.pkl"))
