"""Evaluation: the scripted expert's success rate is reproduced, trials are first episodes only,
the Table 4 / Table 6 layouts match the paper, checkpoints load (and bad ones fail in one line)."""

import csv
import json
import math
import os
import shutil

import jax
import numpy as np
import pytest

from mjx_assembly import make_env
from mjx_assembly.cli_fields import parse_assignments
from mjx_assembly.env.config import EnvConfig
from mjx_assembly.eval.config import eval_env_config, EvalConfig
from mjx_assembly.eval.export import export_policy
from mjx_assembly.eval.policies import expert_policy, load_run
from mjx_assembly.eval.rollout import compile_rollout, evaluate_policy
from mjx_assembly.eval.statistics import summarize
from mjx_assembly.eval.tables import markdown_table, table4, table6, text_table
from mjx_assembly.eval.writers import trial_rows, write_outputs
from mjx_assembly.names import OUTCOMES
from mjx_assembly.train.checkpoint import Checkpointer
from mjx_assembly.train.config import preset
from mjx_assembly.train.trainer import make_train, seed_key
from repo_scripts import load_script

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _eval_py():
    return load_script("eval.py", "eval_cli")


def _expert_eval(experiment, task="square", backend="kinematic", trials=3, **kw):
    cfg = eval_env_config(EnvConfig(task=task, backend=backend), experiment)
    env = make_env(cfg)
    records = evaluate_policy(env, expert_policy(env), EvalConfig(trials=trials, **kw))
    return env, records, summarize(records, cfg.control_dt)


@pytest.mark.parametrize("experiment,task", [(1, "square"), (4, "round")])
def test_expert_success_rate_reproduced_kinematic(experiment, task):
    env, records, s = _expert_eval(experiment, task)
    assert s["trials"] == 3 and s["success_rate"] == 1.0
    assert s["failures"] == {"collision": 0, "out_of_workspace": 0, "timeout": 0, "nan": 0,
                             "nan_action": 0}
    # The expert's episodes take 64-93 steps: 6.4-9.3 s of simulated time at ΔT = 0.1 s.
    assert 6.0 <= s["time_per_assembly_s"] <= 9.5
    assert s["time_std_s"] >= 0.0
    # First episode only: the env auto-resets after success, and nothing of the next episode counts.
    assert (records["length"] < 100).all()
    np.testing.assert_allclose(records["length"] * 0.1, s["time_per_assembly_s"], atol=0.5)
    if experiment == 4:  # the hole is tilted 45° and moved within ±0.1 m
        np.testing.assert_allclose(records["hole_tilt_deg"], 45.0, atol=1e-3)
        assert np.ptp(records["hole_x"]) > 0 and np.abs(records["hole_x"]).max() <= 0.1 + 1e-6


def test_one_compiled_rollout_serves_another_experiment():
    """Experiment 4's trials on experiment 1's env and compiled rollout, with experiment 4's hole
    poses, equal the trials run on experiment 4's own env (what eval.py relies on to compile once)."""
    config = EvalConfig(trials=3)
    env_1 = make_env(eval_env_config(EnvConfig(task="round", backend="kinematic"), 1))
    env_4, own, _ = _expert_eval(4, "round", trials=3)
    policy = expert_policy(env_1)
    compiled = compile_rollout(env_1, policy, config)
    shared = evaluate_policy(env_1, policy, config, hole_env=env_4, compiled=compiled)
    assert np.ptp(shared["hole_x"]) > 0  # experiment 4's poses, not experiment 1's fixed one
    for key in own:
        np.testing.assert_allclose(shared[key], own[key], rtol=1e-5, atol=1e-6, err_msg=key)


def test_step_limit_is_a_timeout():
    _, records, s = _expert_eval(1, trials=2, max_steps=10, chunk_steps=4)
    assert s["success_rate"] == 0.0 and s["timeout_rate"] == 1.0
    assert s["time_per_assembly_s"] is None and s["time_std_s"] is None
    assert (records["length"] == 10).all()  # chunks overshoot the limit; steps past it don't count


# ----------------------------------------------------------------------------- tables and files

def _fake_records(n, successes, length=80, outcome="collision"):
    rec = {o: np.zeros(n, bool) for o in OUTCOMES}
    rec["success"][:successes] = True
    rec[outcome][successes:] = True
    rec["length"] = np.arange(n) + length
    for k in ("return", "max_force_rate", "max_torque_rate", "final_lateral_error",
              "final_orientation_error", "final_depth", "hole_x", "hole_y", "hole_z", "hole_tilt_deg",
              "sum/reward/R_g"):
        rec[k] = np.ones(n, np.float32)
    return rec


def _fake_results():
    results = []
    for label, rate in (("DDPG", 0.5), ("MADDPG", 0.75), ("DMDDPG", 1.0)):
        for task in ("round", "square"):
            for e in (1, 2, 3, 4):
                rec = _fake_records(4, int(4 * rate))
                results.append({"label": label, "task": task, "experiment": e, "run": f"runs/{label}",
                                "summary": summarize(rec, 0.1), "_rec": rec})
    return results


def test_summarize_numbers():
    rec = _fake_records(4, 3, length=50, outcome="out_of_workspace")
    s = summarize(rec, 0.1)
    assert s["success_rate"] == 0.75 and s["successes"] == 3
    assert s["time_per_assembly_s"] == pytest.approx(5.1)  # steps 50, 51, 52 x 0.1 s
    assert s["time_std_s"] == pytest.approx(np.std([5.0, 5.1, 5.2], ddof=1))
    assert s["out_of_workspace_rate"] == 0.25 and s["collision_rate"] == 0.0
    assert s["failures"]["out_of_workspace"] == 1


def test_table4_layout_matches_paper():
    header, rows = table4(_fake_results(), experiment=1)
    groups, cols = header
    assert groups[0] == "Assembly algorithm"
    assert groups[1:] == ["Circular shaft-hole assembly"] * 3 + ["Square shaft-hole assembly"] * 3
    assert cols[1:] == ["Time per assembly(s)", "Standard deviation", "Success rate%"] * 2
    assert [r[0] for r in rows] == ["DDPG", "MADDPG", "DMDDPG"]
    assert rows[2][3] == "100.0" and rows[0][6] == "50.0"
    text = text_table(header, rows)
    assert "Circular shaft-hole assembly" in text and "DMDDPG" in text


def test_table6_layout_matches_paper():
    header, rows = table6(_fake_results(), task="square")
    groups, cols = header
    assert groups == ["Experiment", "DDPG", "DDPG", "MADDPG", "MADDPG", "DMDDPG", "DMDDPG"]
    assert cols[1:] == ["Time per assembly(s)", "Success rate%"] * 3
    assert [r[0] for r in rows] == ["Experiment 1", "Experiment 2", "Experiment 3", "Experiment 4"]
    assert rows[3][6] == "100.0"
    md = markdown_table(header, rows)
    assert md.splitlines()[0].startswith("| Experiment |") and "| Experiment 4 |" in md


def test_write_outputs(tmp_path):
    results = _fake_results()
    trials = []
    for r in results:
        rec = r.pop("_rec")
        trials += trial_rows(r, rec, 0.1)
    paths = write_outputs(str(tmp_path), results, trials, {"command": "test"}, [1, 2, 3, 4])
    data = json.load(open(paths["eval.json"]))
    assert data["command"] == "test" and len(data["results"]) == 24
    md = open(paths["eval.md"]).read()
    assert "Table 4 layout" in md and "Table 6 layout" in md and "failure reasons" in md
    rows = list(csv.DictReader(open(paths["trials.csv"])))
    assert len(rows) == 24 * 4
    assert {r["outcome"] for r in rows} == {"success", "collision"}


# ----------------------------------------------------------------------------------- checkpoints

@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """A real train.py-style run directory: config.json + an orbax checkpoint of an untrained learner."""
    run_dir = str(tmp_path_factory.mktemp("run") / "dmddpg_tiny")
    config = preset("cpu", num_envs=2, replay_capacity=64, warmup_steps=2, hidden_width=16,
                    steps_per_chunk=2, max_episode_steps=20)
    env = make_env(config.env)
    init, _ = make_train(config, env)
    state = jax.jit(init)(seed_key(config))
    config_json = {"preset": "cpu", "config": config.to_dict()}
    os.makedirs(run_dir)
    json.dump(config_json, open(os.path.join(run_dir, "config.json"), "w"))
    ckpt = Checkpointer(os.path.join(run_dir, "checkpoints"), every=1, keep=1)
    ckpt.save(1, state, config_json, {"chunk": 1, "wall_time": 0.0}, force=True)
    ckpt.close()
    return run_dir, state, env


def test_load_run_restores_the_actor(tiny_run):
    run_dir, state, env = tiny_run
    run = load_run(run_dir)
    assert run.label == "DMDDPG" and run.step == 1 and run.num_seeds == 1
    for a, b in zip(jax.tree.leaves(run.actor_params), jax.tree.leaves(state.actor.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    # Deterministic: the policy is the actor's output, no exploration noise.
    obs = jax.random.normal(jax.random.PRNGKey(1), (env.obs_size,))
    fake_state = type("S", (), {"obs": obs})()
    action = run.policy()(fake_state)
    np.testing.assert_allclose(action, run.model.policy(state.actor.params, obs), rtol=1e-6)
    np.testing.assert_array_equal(action, run.policy()(fake_state))


def test_exported_policy_is_small_and_loads_the_same_actor(tiny_run, tmp_path):
    """checkpointing.export_policy: the shippable actor-only copy restores the same parameters."""
    run_dir, state, _ = tiny_run
    out = str(tmp_path / "exported")
    assert export_policy(run_dir, out) == 1
    run = load_run(out)
    assert run.label == "DMDDPG" and run.step == 1
    for a, b in zip(jax.tree.leaves(run.actor_params), jax.tree.leaves(state.actor.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    size = sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(out) for f in fs)
    full = sum(os.path.getsize(os.path.join(d, f)) for d, _, fs in os.walk(run_dir) for f in fs)
    assert size < full / 2, (size, full)   # no replay buffer, env states or optimizer moments
    assert json.load(open(os.path.join(out, "config.json")))["exported_from"] == {
        "run_dir": os.path.normpath(run_dir), "step": 1, "actor": "online"}


def test_an_averaged_run_is_evaluated_and_exported_as_its_average(tiny_run, tmp_path):
    """actor_average_rate > 0: eval.py and the export read the slow average, not the online actor."""
    _, state, _ = tiny_run
    average = jax.tree.map(lambda x: 0.5 * x + 0.01, state.actor.params)
    config = preset("cpu", num_envs=2, replay_capacity=64, warmup_steps=2, hidden_width=16,
                    steps_per_chunk=2, max_episode_steps=20, actor_average_rate=0.01)
    run_dir = str(tmp_path / "averaged")
    os.makedirs(run_dir)
    config_json = {"preset": "cpu", "config": config.to_dict()}
    json.dump(config_json, open(os.path.join(run_dir, "config.json"), "w"))
    ckpt = Checkpointer(os.path.join(run_dir, "checkpoints"), every=1, keep=1)
    ckpt.save(1, state._replace(actor_average=average), config_json, {"chunk": 1, "wall_time": 0.0}, force=True)
    ckpt.close()
    out = str(tmp_path / "exported")
    export_policy(run_dir, out)
    assert json.load(open(os.path.join(out, "config.json")))["exported_from"]["actor"] == "average"
    again = str(tmp_path / "exported_again")  # an export of the export still says what it holds
    export_policy(out, again)
    assert json.load(open(os.path.join(again, "config.json")))["exported_from"]["actor"] == "average"
    for path in (run_dir, out, again):
        run = load_run(path)
        assert run.actor == "average"
        for a, b in zip(jax.tree.leaves(run.actor_params), jax.tree.leaves(average)):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_eval_cli_on_checkpoint(tiny_run, tmp_path, capsys):
    run_dir, _, _ = tiny_run
    out = tmp_path / "eval"
    code = _eval_py().main(["--checkpoint", run_dir, "--trials", "2", "--out", str(out),
                            "--chunk-steps", "10"])
    assert code == 0
    printed = capsys.readouterr().out
    assert "Table 4 layout" in printed and "DMDDPG" in printed
    data = json.load(open(out / "eval.json"))
    (result,) = data["results"]
    assert result["run"] == run_dir and result["checkpoint_step"] == 1
    assert result["train_config"]["agent"]["algo"] == "dmddpg"
    assert result["env_config"]["max_episode_steps"] == 20
    assert result["summary"]["trials"] == 2
    assert len(list(csv.DictReader(open(out / "trials.csv")))) == 2


def _one_line_error(capsys, argv):
    with pytest.raises(SystemExit) as e:
        code = _eval_py().main(argv)
        raise SystemExit(code)
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2, err
    assert err.startswith("eval.py: error:") and "\n" not in err and "Traceback" not in err
    return err


def test_bad_checkpoints_exit_2_one_line(tiny_run, tmp_path, capsys):

    run_dir, _, _ = tiny_run
    assert "no such run directory" in _one_line_error(capsys, ["--checkpoint", str(tmp_path / "nope")])
    empty = tmp_path / "empty"
    empty.mkdir()
    assert "no config.json" in _one_line_error(capsys, ["--checkpoint", str(empty)])
    # A config that no longer matches what was saved (hidden width changed): incompatible.
    edited = tmp_path / "edited"
    shutil.copytree(run_dir, edited)
    data = json.load(open(edited / "config.json"))
    data["config"]["agent"]["hidden_width"] = 32
    json.dump(data, open(edited / "config.json", "w"))
    assert "does not match" in _one_line_error(capsys, ["--checkpoint", str(edited), "--trials", "1"])
    no_ckpt = tmp_path / "no_ckpt"
    no_ckpt.mkdir()
    shutil.copy(edited / "config.json", no_ckpt / "config.json")
    assert "no checkpoints/" in _one_line_error(capsys, ["--checkpoint", str(no_ckpt)])
    assert "no step 7" in _one_line_error(capsys, ["--checkpoint", run_dir, "--step", "7"])


def test_bad_options_exit_2(capsys, tmp_path):
    assert "--trials" in _one_line_error(capsys, ["--trials", "0"])
    assert "--experiment" in _one_line_error(capsys, ["--experiment", "6"])
    assert "needs --checkpoint" in _one_line_error(capsys, ["--policy", "checkpoint"])
    assert ".gif or .mp4" in _one_line_error(capsys, ["--video", "out.avi"])
    assert "needs --policy search" in _one_line_error(capsys, ["--search", "follow_wall=0.2"])
    assert "no_such_field" in _one_line_error(capsys, ["--policy", "search", "--search", "no_such_field=1"])
    assert "follow_wall must be >= 0" in _one_line_error(capsys, ["--policy", "search", "--search", "follow_wall=-1"])
    assert "follow_depth" in _one_line_error(capsys, ["--policy", "search", "--search", "follow_depth=deep"])
    assert "needs EnvConfig.admittance" in _one_line_error(
        capsys, ["--policy", "search", "--backend", "kinematic", "--trials", "1", "--search",
                 "follow_wall=0.2", "--out", str(tmp_path / "refused")])


def test_eval_env_config_follows_the_experiments():
    base = EnvConfig(start_noise=0.1, hole_tilt_range=0.2, obs_joint_angles=True)
    c3 = eval_env_config(base, 3)
    assert c3.hole_tilt == pytest.approx(math.radians(45)) and c3.hole_pos_range == (0.0, 0.0)
    assert c3.start_noise == 0.0 and c3.hole_tilt_range == 0.0  # the paper's test conditions
    assert c3.obs_joint_angles  # what the policy observes stays as trained
    assert eval_env_config(base, 2, paper_conditions=False).start_noise == 0.1


SHIPPED = ("dmddpg_square", "dmddpg_round", "dmddpg_square_3seeds", "dmddpg_round_3seeds",
           "dmddpg_square_gpu_mjx", "dmddpg_square_rl_cpu")


# Each MJX evaluation compiles its own rollout (about 20 s on a CPU), so MJX checks one actor
# per hole and per training backend (the round toy-trained one is the randomized actor below);
# every shipped actor still runs on the toy above, which shares the observation layout and the
# action mapping with MJX.
MJX_SHIPPED = ("dmddpg_square_gpu_mjx",)
MJX_RANDOMIZED = ("dmddpg_round_gpu_randomized", "dmddpg_square_gpu_mjx_randomized")


def _on_backends(cases: list[tuple], on_mjx: tuple[str, ...]) -> list:
    """Each case (its first entry the folder) on the toy, and on MJX (slow) where named."""
    return [param for case in cases for param in
            [(*case, "kinematic")]
            + ([pytest.param(*case, "mjx", marks=pytest.mark.slow)] if case[0] in on_mjx else [])]


@pytest.mark.parametrize("name,backend", _on_backends([(n,) for n in SHIPPED], MJX_SHIPPED))
def test_shipped_policies_still_assemble(name, backend, tmp_path):
    """The actors in checkpoints/ must keep working with this version of the env (observation
    layout, action mapping, physics): each assembled its hole on MJX when it was shipped."""
    out = tmp_path / "eval"
    path = os.path.join(ROOT, "checkpoints", name)
    seeds = json.load(open(os.path.join(path, "config.json")))["config"]["num_seeds"]
    # Every seed on the toy; one on MJX, whose compile per seed costs about 20 s of CPU.
    only_first = ["--seed-index", "0"] if backend == "mjx" and seeds > 1 else []
    assert _eval_py().main(["--checkpoint", path, "--backend", backend, "--trials", "1",
                            "--out", str(out), *only_first]) == 0
    rows = list(csv.DictReader(open(out / "trials.csv")))
    assert [r["outcome"] for r in rows] == ["success"] * (1 if only_first else seeds), rows
    assert all(float(r["time_s"]) < 20.0 for r in rows)


COMPARED = ("dmddpg_square_gpu_cmp", "maddpg_square_gpu_cmp", "ddpg_square_gpu_cmp")
"""The three algorithms trained side by side on the H100 (3 seeds each, 75 s; benchmarks/RESULTS.md,
session 6). Not every seed assembles (MADDPG's seed 1 hovers at the entrance), so each seed must
reproduce the outcome it shipped with: the deterministic toy rollout of the paper's start pose."""


@pytest.mark.parametrize("name", COMPARED)
def test_shipped_comparison_reproduces_its_eval(name, tmp_path):
    out = tmp_path / "eval"
    path = os.path.join(ROOT, "checkpoints", name)
    assert _eval_py().main(["--checkpoint", path, "--backend", "kinematic", "--trials", "1",
                            "--experiment", "1", "--out", str(out)]) == 0
    shipped = {}
    for r in csv.DictReader(open(os.path.join(path, "eval_cpu_kin", "trials.csv"))):
        shipped.setdefault(r["seed"], (r["outcome"], r["steps"]))
    rows = list(csv.DictReader(open(out / "trials.csv")))
    assert {r["seed"]: (r["outcome"], r["steps"]) for r in rows} == shipped


GPU_REWARD_ONLY = ("dmddpg_square_rl_gpu_mjx", "dmddpg_round_rl_gpu_mjx", "dmddpg_round_rl_gpu_mjx_s1",
                   "dmddpg_square_rl_gpu_mjx_s1", "dmddpg_square_rl_gpu_mjx_s2",
                   "dmddpg_round_rl_gpu_mjx_s2")
"""Learnt from reward alone on MJX contact physics on one H200 or H100 (``gpu_rl``, the hole pose
drawn per episode; benchmarks/RESULTS.md, sessions 31, 33-35 and 37): square seeds 0-2 and round
seeds 0 and 2 trained by ``python train.py --task T --seed S`` (300,000 episodes; square seed 2 and
round seed 2 on an H100), round seed 1 the same with the actors' learning rate decayed from chunk 50
(``--actor-lr-decay-begin 39600 --actor-lr-decay-updates 8000``, H200): 256/256 of eval.py's MJX
trials in each of experiments 1-4 on this CPU and 32/32 in each on the toy."""


RANDOMIZED = (("dmddpg_square_randomized_3seeds", 1), ("dmddpg_square_gpu_randomized", 0),
              ("dmddpg_round_gpu_randomized", 0), ("dmddpg_square_gpu_mjx_randomized", 0),
              ("dmddpg_square_rl_cpu_randomized", 0), *((name, 0) for name in GPU_REWARD_ONLY))
"""(folder, seed index) of the actors trained with the hole pose drawn per episode (tilt in
[-7.5°, 47.5°], position ±0.1 m): the CPU run's seed 1 assembled 16/16 in each experiment of
Sec 5.3 on the toy and 8/8 on MJX when shipped; the three H100 runs (two on the toy, one on MJX)
256/256 in each on MJX; the reward-only CPU run (``cpu_rl``, no expert anywhere) 32/32 in each on
the toy; the reward-only H200 runs (GPU_REWARD_ONLY) as said there."""


@pytest.mark.parametrize("name,seed_index,backend", _on_backends(list(RANDOMIZED), MJX_RANDOMIZED))
def test_shipped_randomized_policy_generalizes(name, seed_index, backend, tmp_path):
    """Table 6: the randomized-pose actors keep assembling in all four experiments."""
    out = tmp_path / "eval"
    path = os.path.join(ROOT, "checkpoints", name)
    trials = 16 if backend == "kinematic" else 1  # one compiled rollout serves all four experiments
    assert _eval_py().main(["--checkpoint", path, "--backend", backend, "--trials", str(trials),
                            "--seed-index", str(seed_index), "--experiment", "all", "--out", str(out)]) == 0
    rows = list(csv.DictReader(open(out / "trials.csv")))
    successes = {e: sum(r["outcome"] == "success" for r in rows if r["experiment"] == e)
                 for e in ("1", "2", "3", "4")}
    assert len(rows) == 4 * trials, rows
    assert successes == {e: trials for e in successes}, rows


@pytest.mark.parametrize("name", GPU_REWARD_ONLY)
def test_shipped_gpu_reward_only_policies_were_trained_from_reward_alone_on_mjx(name):
    """Their toy evaluation is test_shipped_randomized_policy_generalizes (RANDOMIZED)."""
    config = json.load(open(os.path.join(ROOT, "checkpoints", name, "config.json")))["config"]
    assert config["expert_fraction"] == 0 and config["agent"]["bc_weight"] == 0
    assert config["env"]["backend"] == "mjx" and config["env"]["start_curriculum"]


def test_rebuilt_actor_checkpoint_equals_the_shipped_one(tmp_path):
    """benchmarks/rebuild_actor_checkpoint.py, which made the orbax folders of the GPU_REWARD_ONLY
    exports from their actor.npz, gives back the parameters a full export holds, leaf for leaf."""
    rebuild = load_script("benchmarks/rebuild_actor_checkpoint.py")
    shipped = os.path.join(ROOT, "checkpoints", "dmddpg_square_rl_cpu_anywhere")
    copy = tmp_path / "export"
    shutil.copytree(shipped, copy, ignore=shutil.ignore_patterns("checkpoints", "eval*"))
    assert rebuild.main([str(copy)]) == 0
    want, got = load_run(shipped), load_run(str(copy))
    assert (got.step, got.actor) == (want.step, want.actor)
    assert jax.tree.structure(got.actor_params) == jax.tree.structure(want.actor_params)
    assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(got.actor_params),
                                                     jax.tree.leaves(want.actor_params)))


def test_shipped_reward_only_round_policy_assembles_on_the_toy(tmp_path):
    """The round hole learnt from reward alone (``cpu_rl``, hole pose drawn per episode, seed 0,
    480 chunks on the CPU; benchmarks/LEVERS_CPU.md, session 15): shipped with 32 / 32 / 32 / 29
    of 32 toy trials in experiments 1-4 (experiment 4: 3 collisions). The bound leaves room for a
    trial or two that another CPU's rounding tips over; an actor that has forgotten the task gets
    none of them (seed 1 of the same run, 0 / 0 / 32 / 32)."""
    out = tmp_path / "eval"
    path = os.path.join(ROOT, "checkpoints", "dmddpg_round_rl_cpu_randomized")
    assert _eval_py().main(["--checkpoint", path, "--backend", "kinematic", "--trials", "32",
                            "--experiment", "all", "--out", str(out)]) == 0
    rows = list(csv.DictReader(open(out / "trials.csv")))
    successes = [sum(r["outcome"] == "success" for r in rows if r["experiment"] == str(e))
                 for e in (1, 2, 3, 4)]
    assert all(n >= 27 for n in successes), successes


ANYWHERE = ["--env", "hole_pos_range=[0.1,0.1]", "--env", "hole_height_range=0.05",
            "--env", "hole_tilt=0.34906585", "--env", "hole_tilt_range=0.47996554",
            "--env", "hole_tilt_axis_range=3.14159265", "--env", "hole_yaw_range=0.17453293"]
"""The whole pose set of issue 18 item 7 (the hole tilted towards any side by up to 47.5°, ±5 cm
of height, ±10° of yaw, ±0.1 m) as ``--experiment 1`` flags, the way the shipped ``_anywhere``
actors were evaluated before it was named experiment 5."""


def test_experiment_5_is_the_whole_pose_set_the_anywhere_actors_were_evaluated_on():
    """``--experiment 5`` gives the env that ``--experiment 1`` and the six ANYWHERE flags gave, so
    the shipped rates (measured the second way) are rates on experiment 5."""
    base = EnvConfig(hole_tilt_range=0.61086524, hole_yaw_range=0.3, start_noise=0.01)
    flags = dict(parse_assignments(None, ANYWHERE[1::2], "--env"))
    assert eval_env_config(base, 5) == eval_env_config(base, 1).replace(**flags)
    assert eval_env_config(base, 5) != eval_env_config(base, 4)


@pytest.mark.parametrize("hole,shipped", [("square", 61), ("round", 61)])
def test_shipped_anywhere_policies_assemble_the_whole_pose_set(hole, shipped, tmp_path):
    """The reward-only actors for the hole anywhere (``cpu_rl`` + critic layer norm, the square's
    trained on tilts up to 55°, the checkpoint chosen on eval seed 8's poses; benchmarks/LEVERS_CPU.md,
    sessions 20-22) on the 64 toy poses of eval seed 7 they shipped with (61 and 61 of 64; 94.9% and
    96.1% of 256 on MJX). The bound leaves four trials to another CPU's rounding; an actor that has
    lost the set, as the round runs' last checkpoints did (0, 23, 39 of 64), is far below it."""
    out = tmp_path / "eval"
    path = os.path.join(ROOT, "checkpoints", f"dmddpg_{hole}_rl_cpu_anywhere")
    assert _eval_py().main(["--checkpoint", path, "--backend", "kinematic", "--trials", "64",
                            "--experiment", "5", "--seed", "7", "--out", str(out)]) == 0
    rows = list(csv.DictReader(open(out / "trials.csv")))
    assert len(rows) == 64 and sum(r["outcome"] == "success" for r in rows) >= shipped - 4
    assert "| Experiment 5 |" in (out / "eval.md").read_text()
