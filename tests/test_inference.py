"""The exported numpy actor (mjx_assembly.inference) reproduces the JAX actor's actions."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from types import SimpleNamespace

import jax
import numpy as np
import pytest

from mjx_assembly import inference
from mjx_assembly.eval.export import export_policy
from mjx_assembly.eval.policies import load_run
from mjx_assembly.train.logs import metrics_file, read_metrics

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module", params=["dmddpg_square", "dmddpg_square_3seeds", "ddpg_square_gpu_cmp"])
def exported(request, tmp_path_factory):
    out = str(tmp_path_factory.mktemp(request.param))
    export_policy(os.path.join(ROOT, "checkpoints", request.param), out)
    return out


def test_export_of_a_shipped_policy_carries_its_packed_metrics(exported):
    """The shipped folders keep metrics.jsonl.gz only; an export of one keeps that record as is."""
    assert metrics_file(exported) == os.path.join(exported, "metrics.jsonl.gz")
    rows = read_metrics(exported)
    assert rows and [r["chunk"] for r in rows] == list(range(1, len(rows) + 1))


def _observations(size: int, n: int = 64) -> np.ndarray:
    # Observations of the env's scale and beyond: metres, unit quaternions, radians, saturated extras.
    return np.random.default_rng(0).normal(0.0, 1.0, (n, size)).astype(np.float32)


def test_numpy_actor_matches_the_jax_actor(exported):
    run = load_run(exported)
    with open(os.path.join(exported, "policy.json")) as f:
        spec = json.load(f)
    obs = _observations(spec["observation"]["size"])
    for seed in range(run.num_seeds):
        policy = run.policy(seed)  # a function of the env state; it reads state.obs only
        want = np.asarray(jax.jit(lambda o: policy(SimpleNamespace(obs=o)))(obs))
        got = inference.load(exported, seed_index=seed)(obs)
        np.testing.assert_allclose(got, want, atol=1e-5, rtol=0)
        assert got.shape == (len(obs), 6) and np.abs(got).max() <= 1.0
        np.testing.assert_allclose(inference.load(exported, seed)(obs[0]), want[0], atol=1e-5, rtol=0)
    # The layout in policy.json is the env's: every observation entry is named once.
    named = sorted(i for field in spec["observation"]["fields"] for i in field["indices"])
    assert named == list(range(spec["observation"]["size"]))
    assert sorted(i for a in spec["agents"] for i in a["action_indices"]) == list(range(6))


def test_exported_folder_runs_with_numpy_alone(exported):
    obs = _observations(json.load(open(os.path.join(exported, "policy.json")))["observation"]["size"], 4)
    want = inference.load(exported)(obs)
    np.save(os.path.join(exported, "obs.npy"), obs)
    code = ("import sys, numpy as np; sys.path.insert(0, sys.argv[1]); import policy; "
            "a = policy.load(sys.argv[1])(np.load(sys.argv[1] + '/obs.npy')); "
            "assert not {'jax', 'mujoco', 'flax', 'mjx_assembly'} & set(sys.modules), sorted(sys.modules); "
            "np.save(sys.argv[1] + '/act.npy', a)")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run([sys.executable, "-c", code, exported], cwd="/", capture_output=True, text=True,
                          timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    np.testing.assert_array_equal(np.load(os.path.join(exported, "act.npy")), want)


def test_bad_inputs_fail_clearly(exported):
    act = inference.load(exported)
    with pytest.raises(ValueError, match="entries"):
        act(np.zeros(3))
    with pytest.raises(ValueError, match="seed_index"):
        inference.load(exported, seed_index=5)
