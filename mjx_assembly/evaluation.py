"""Deterministic evaluation: the paper's assembly tests (Sec 4.4, Table 4) and generalization
experiments (Sec 5.3, Table 6).

A *trial* is the first episode of one env. Every trial runs in parallel: the rollout is a jitted
``lax.scan`` over ``chunk_steps`` env steps of all trials at once (``vmap``), repeated from the host
until every trial has finished its first episode or the step limit is reached. The env resets
finished episodes by itself; the rollout freezes a trial's record at its first ``done`` and ignores
whatever the env runs afterwards, so an auto-reset episode never leaks into the statistics.

The policy is deterministic: a trained actor's output as is (no exploration noise), or the scripted
expert. A policy here is ``policy(state) -> action`` on one unbatched env ``State``; the rollout
vmaps it. ``obs_policy`` wraps a function of the observation alone (what a trained actor sees).

Statistics per (policy, task, experiment), as in Table 4: time per assembly in simulated seconds
(episode length x ΔT) over the successful trials, its standard deviation, and the success rate;
besides those, the collision rate and how the failures ended (collision / left workspace / timeout /
nan / nan_action).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from mjx_assembly.checkpointing import CheckpointError
from mjx_assembly.config import ConfigError, EnvConfig, experiment_config
from mjx_assembly.names import display_name

Policy = Callable[[Any], jax.Array]
"""``policy(state) -> action[6]`` for one unbatched env state (vmapped by the rollout)."""

OUTCOMES = ("success", "collision", "out_of_workspace", "timeout", "nan", "nan_action")
"""How a trial ends; exactly one per trial. 'timeout' = step limit reached (env truncation or the
rollout's own limit) without success or failure. 'nan_action' = the policy gave a non-finite action
at some step of a trial that did not succeed: the env zeroes such actions, so the trial would
otherwise show as a timeout (or whatever the frozen arm ran into)."""

FAILURE_REASONS = ("collision", "out_of_workspace", "timeout", "nan", "nan_action")


TASK_TITLES = {"round": "Circular shaft-hole assembly", "square": "Square shaft-hole assembly"}
"""Column-group titles of Table 4 (circular first, as in the paper)."""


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
    config = config.replace(start_curriculum=False)
    if paper_conditions:
        defaults = EnvConfig()
        config = config.replace(start_qpos=defaults.start_qpos, start_noise=0.0,
                                hole_tilt_range=0.0, hole_yaw_range=0.0, hole_pos=defaults.hole_pos)
    return experiment_config(experiment, config)


def obs_policy(fn: Callable[[jax.Array], jax.Array]) -> Policy:
    """A policy of the observation alone (``fn(obs[S]) -> action[6]``) as a state policy."""
    return lambda state: fn(state.obs)


# ---------------------------------------------------------------------------------------- rollout

def _hole_tilt(hole_rot: jax.Array) -> jax.Array:
    """Angle between the hole axis and the world vertical, rad."""
    return jnp.arccos(jnp.clip(hole_rot[2, 2], -1.0, 1.0))


def _reward_terms(env) -> list[str]:
    from mjx_assembly import rewards

    return [f"reward/{t}" for t in rewards.REWARD_TERMS]


def reset_inputs(env, keys: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """``env.reset_inputs`` over a batch of keys: reset keys, hole positions ``[N, 3]`` and
    quaternions ``[N, 4]``.

    Drawn apart from the rollout so that one compiled rollout serves every experiment: the
    experiments differ only in the range of the hole poses (Sec 5.3), and the physics model does
    not depend on them (the hole is a mocap body placed per state).
    """
    return jax.jit(jax.vmap(env.reset_inputs))(keys)


def make_rollout(env, policy: Policy, max_steps: int, chunk_steps: int, record: bool = False):
    """``(init(*reset_inputs(env, keys)) -> carry, run_chunk(carry) -> (carry, trace))``, both
    jitted and batched over trials.

    ``carry = (env_states, records)``. ``records`` per trial: ``active`` (first episode still
    running), the outcome flags, ``length`` (steps of the first episode), ``return``, the sum of each
    reward term, the largest force and torque rates seen, the final tracking errors, and the hole
    pose the trial was given. With ``record`` the chunk also returns a per-step trace (joint angles,
    hole pose, reward terms, force/torque rates) for videos.
    """
    terms = _reward_terms(env)

    def init_one(key, hole_pos, hole_quat):
        state = env.reset_with_hole(key, hole_pos, hole_quat)
        zero = jnp.zeros((), jnp.float32)
        rec = {
            "active": jnp.ones((), bool),
            "t": jnp.zeros((), jnp.int32),
            "length": jnp.zeros((), jnp.int32),
            "return": zero,
            **{o: jnp.zeros((), bool) for o in OUTCOMES},
            "max_force_rate": zero,
            "max_torque_rate": zero,
            "final_lateral_error": zero,
            "final_orientation_error": zero,
            "final_depth": zero,
            "nan_action_steps": jnp.zeros((), jnp.int32),
            "hole_x": state.info["hole_pos"][0],
            "hole_y": state.info["hole_pos"][1],
            "hole_z": state.info["hole_pos"][2],
            "hole_tilt_deg": jnp.degrees(_hole_tilt(state.info["hole_rot"])),
            **{f"sum/{t}": zero for t in terms},
        }
        return state, rec

    def step_one(carry):
        state, rec = carry
        action = policy(state)
        nxt = env.step(state, action)
        m = nxt.metrics
        # A trial is live until its first episode ends; steps past the limit count for nothing.
        live = rec["active"] & (rec["t"] < max_steps)
        done = live & (nxt.done > 0)
        new = dict(rec)
        new["t"] = rec["t"] + 1
        new["length"] = jnp.where(live, rec["length"] + 1, rec["length"])
        new["return"] = jnp.where(live, rec["return"] + nxt.reward, rec["return"])
        for t in terms:
            new[f"sum/{t}"] = jnp.where(live, rec[f"sum/{t}"] + m[t], rec[f"sum/{t}"])
        new["max_force_rate"] = jnp.where(live, jnp.maximum(rec["max_force_rate"], m["force_rate"]),
                                          rec["max_force_rate"])
        new["max_torque_rate"] = jnp.where(live, jnp.maximum(rec["max_torque_rate"], m["torque_rate"]),
                                           rec["max_torque_rate"])
        for k, src in (("final_lateral_error", "lateral_error"),
                       ("final_orientation_error", "orientation_error"), ("final_depth", "depth")):
            new[k] = jnp.where(live, m[src], rec[k])
        new["success"] = rec["success"] | (done & (m["success"] > 0))
        new["collision"] = rec["collision"] | (done & (m["collision"] > 0))
        new["out_of_workspace"] = rec["out_of_workspace"] | (done & (m["out_of_workspace"] > 0))
        new["nan"] = rec["nan"] | (done & (m["nan"] > 0))
        new["nan_action_steps"] = rec["nan_action_steps"] + (live & (m["nan_action"] > 0)).astype(jnp.int32)
        # Env truncation (its own step limit) is a timeout; so is reaching the rollout's limit.
        truncated = done & (m["success"] + m["collision"] + m["out_of_workspace"] + m["nan"] == 0)
        hit_limit = live & ~done & (new["t"] >= max_steps)
        new["timeout"] = rec["timeout"] | truncated | hit_limit
        new["active"] = live & ~done & ~hit_limit
        trace = None
        if record:
            # On the done step the env has already reset itself; show the last pre-step pose then.
            qpos = jnp.where(done, state.data.qpos, nxt.data.qpos)
            trace = {
                "live": live,
                "qpos": qpos,
                "mocap_pos": state.data.mocap_pos,
                "mocap_quat": state.data.mocap_quat,
                "reward": nxt.reward,
                "force_rate": m["force_rate"],
                "torque_rate": m["torque_rate"],
                "lateral_error": m["lateral_error"],
                "orientation_error": m["orientation_error"],
                "depth": m["depth"],
                **{t: m[t] for t in terms},
            }
        return (nxt, new), trace

    batched_step = jax.vmap(step_one)

    def run_chunk(carry):
        return jax.lax.scan(lambda c, _: batched_step(c), carry, None, length=chunk_steps)

    return jax.jit(jax.vmap(init_one)), jax.jit(run_chunk)


def rollout(env, policy: Policy, keys: jax.Array, max_steps: int, chunk_steps: int = 25,
            record: bool = False, compiled=None, hole_env=None,
            on_chunk: Callable[[int], None] | None = None) -> tuple[dict[str, np.ndarray], dict | None]:
    """Run every trial's first episode; per-trial records (numpy) and, with ``record``, traces.

    Traces are ``[trials, steps, ...]`` arrays plus ``live[trials, steps]`` (the step belongs to
    the trial's first episode). ``compiled`` reuses a ``make_rollout`` pair across calls; hole
    poses come from ``hole_env`` (another experiment's env of the same task), else from ``env``.
    ``on_chunk(steps)`` is called after each scan of ``chunk_steps`` steps, and once more with the
    steps skipped when every trial ends early.
    """
    init, run_chunk = compiled or make_rollout(env, policy, max_steps, chunk_steps, record)
    carry = init(*reset_inputs(hole_env or env, keys))
    traces = []
    steps = 0
    while steps < max_steps:
        carry, trace = run_chunk(carry)
        steps += chunk_steps
        if record:
            traces.append(jax.device_get(trace))
        finished = not bool(jnp.any(carry[1]["active"]))
        if on_chunk is not None:
            on_chunk(chunk_steps + (-(-max_steps // chunk_steps) * chunk_steps - steps if finished else 0))
        if finished:
            break
    records = {k: np.asarray(v) for k, v in jax.device_get(carry[1]).items()}
    records.pop("active"), records.pop("t")
    # A failed trial that saw a non-finite action failed because of it, whatever it ended in.
    records["nan_action"] = (records["nan_action_steps"] > 0) & ~records["success"]
    for o in OUTCOMES:
        if o not in ("success", "nan_action"):
            records[o] = records[o] & ~records["nan_action"]
    if not record:
        return records, None
    # scan stacks time first: [steps, trials, ...] -> [trials, steps, ...]
    joined = {k: np.concatenate([np.swapaxes(np.asarray(t[k]), 0, 1) for t in traces], axis=1)
              for k in traces[0]}
    return records, joined


def compile_rollout(env, policy: Policy, config: EvalConfig):
    """The ``make_rollout`` pair :func:`evaluate_policy` runs for ``config`` (reusable across
    experiments through its ``compiled`` argument)."""
    return make_rollout(env, policy, config.max_steps or env.config.max_episode_steps, config.chunk_steps)


def evaluate_policy(env, policy: Policy, config: EvalConfig, hole_env=None,
                    compiled=None, progress: str | None = None) -> dict[str, np.ndarray]:
    """Per-trial records of ``config.trials`` trials (batched by ``config.batch_trials``).

    ``hole_env``: draw the hole poses from this env's experiment instead of ``env``'s, so the
    rollout compiled for ``env`` (pass it back as ``compiled``, from :func:`compile_rollout`) runs
    every experiment: four experiments cost one compile instead of four. ``progress``: a label to
    show a compile line and a progress bar under (an MJX rollout compiles for about a minute on a
    CPU, silently otherwise).
    """
    max_steps = config.max_steps or env.config.max_episode_steps
    keys = jax.random.split(jax.random.PRNGKey(config.seed), config.trials)
    batch = min(config.batch_trials or config.trials, config.trials)
    compiled = compiled or compile_rollout(env, policy, config)
    bar = None
    if progress is not None:
        from mjx_assembly.logging_utils import RolloutProgress

        batches = -(-config.trials // batch)
        # jax.jit compiles on the first call; a function that has run before has a cache entry.
        fresh = getattr(compiled[1], "_cache_size", lambda: 0)() == 0
        bar = RolloutProgress(progress, batches * -(-max_steps // config.chunk_steps) * config.chunk_steps,
                              compiling=fresh)
    parts = []
    try:
        for start in range(0, config.trials, batch):
            chunk = keys[start:start + batch]
            pad = batch - chunk.shape[0]
            if pad:  # one compiled shape: pad the last batch with repeats, dropped below
                chunk = jnp.concatenate([chunk, jnp.repeat(chunk[-1:], pad, axis=0)])
            records, _ = rollout(env, policy, chunk, max_steps, config.chunk_steps, compiled=compiled,
                                 hole_env=hole_env, on_chunk=bar.update if bar else None)
            parts.append({k: v[:batch - pad] for k, v in records.items()})
    finally:
        if bar is not None:
            bar.close()
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


# ------------------------------------------------------------------------------------- statistics

def summarize(records: dict[str, np.ndarray], control_dt: float) -> dict[str, Any]:
    """Table 4 figures of one evaluation. Times are simulated seconds (steps x ΔT).

    The standard deviation is the sample std (ddof=1) of the successful trials' times; 0 with one
    success and None with none.
    """
    n = int(records["success"].shape[0])
    success = records["success"].astype(bool)
    times = records["length"][success].astype(np.float64) * control_dt
    n_success = int(success.sum())
    counts = {o: int(records[o].astype(bool).sum()) for o in OUTCOMES}
    rate = lambda k: counts[k] / n if n else None
    out: dict[str, Any] = {
        "trials": n,
        "successes": n_success,
        "success_rate": n_success / n if n else None,
        "time_per_assembly_s": float(times.mean()) if n_success else None,
        "time_std_s": (float(times.std(ddof=1)) if n_success > 1 else 0.0) if n_success else None,
        "time_min_s": float(times.min()) if n_success else None,
        "time_max_s": float(times.max()) if n_success else None,
        "collision_rate": rate("collision"),
        "out_of_workspace_rate": rate("out_of_workspace"),
        "timeout_rate": rate("timeout"),
        "nan_rate": rate("nan"),
        "nan_action_rate": rate("nan_action"),
        "failures": {k: counts[k] for k in FAILURE_REASONS},
        "mean_episode_length_steps": float(records["length"].mean()) if n else None,
        "mean_return": float(records["return"].mean()) if n else None,
        "max_force_rate": float(records["max_force_rate"].max()) if n else None,
        "max_torque_rate": float(records["max_torque_rate"].max()) if n else None,
        "mean_return_by_term": {k[len("sum/reward/"):]: float(v.mean())
                                for k, v in records.items() if k.startswith("sum/reward/")},
    }
    return out


# ------------------------------------------------------------------------------------------ tables

def _fmt(value: float | None, spec: str) -> str:
    return "-" if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, spec)


def _pct(value: float | None) -> str:
    return _fmt(None if value is None else 100.0 * value, ".1f")


def markdown_table(header: list[list[str]] | list[str], rows: list[list[str]]) -> str:
    """A GitHub markdown table; a two-level header is flattened as 'group: column'."""
    if header and isinstance(header[0], list):
        groups, cols = header
        flat = [f"{g}: {c}" if g and c else (g or c) for g, c in zip(groups, cols)]
    else:
        flat = list(header)
    lines = ["| " + " | ".join(flat) + " |", "|" + "|".join("---" for _ in flat) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def table4(results: list[dict], experiment: int = 1) -> tuple[list[list[str]], list[list[str]]]:
    """Table 4 layout: a row per policy ('Assembly algorithm'), a column group per task (circular
    first) with time per assembly (s), standard deviation and success rate %."""
    tasks = [t for t in ("round", "square") if any(r["task"] == t for r in results)]
    labels = _unique([r["label"] for r in results])
    groups, cols = ["Assembly algorithm"], [""]
    for t in tasks:
        groups += [TASK_TITLES[t]] * 3
        cols += ["Time per assembly(s)", "Standard deviation", "Success rate%"]
    rows = []
    for label in labels:
        row = [label]
        for t in tasks:
            s = _find(results, label=label, task=t, experiment=experiment)
            row += ([_fmt(s["time_per_assembly_s"], ".2f"), _fmt(s["time_std_s"], ".2f"),
                     _pct(s["success_rate"])] if s else ["-", "-", "-"])
        rows.append(row)
    return [groups, cols], rows


def failure_table(results: list[dict], experiment: int | None = None) -> tuple[list[str], list[list[str]]]:
    """What the paper's tables leave out: collision rate and how each failure ended."""
    header = ["Policy", "Task", "Experiment", "Trials", "Success rate%", "Collision rate%",
              "Collision", "Left workspace", "Timeout", "NaN", "NaN action", "Mean return",
              "Max force rate (N/s)", "Max torque rate (N·m/s)"]
    rows = []
    for r in results:
        if experiment is not None and r["experiment"] != experiment:
            continue
        s = r["summary"]
        f = s["failures"]
        rows.append([r["label"], r["task"], str(r["experiment"]), str(s["trials"]), _pct(s["success_rate"]),
                     _pct(s["collision_rate"]), str(f["collision"]), str(f["out_of_workspace"]),
                     str(f["timeout"]), str(f["nan"]), str(f.get("nan_action", 0)),
                     _fmt(s["mean_return"], ".2f"),
                     _fmt(s["max_force_rate"], ".2f"), _fmt(s["max_torque_rate"], ".3f")])
    return header, rows


def table6(results: list[dict], task: str = "square") -> tuple[list[list[str]], list[list[str]]]:
    """Table 6 layout: rows Experiment 1-4, a column group per policy with time per assembly (s)
    and success rate %."""
    labels = _unique([r["label"] for r in results if r["task"] == task])
    groups, cols = ["Experiment"], [""]
    for label in labels:
        groups += [label, label]
        cols += ["Time per assembly(s)", "Success rate%"]
    rows = []
    for e in (1, 2, 3, 4):
        row = [f"Experiment {e}"]
        for label in labels:
            s = _find(results, label=label, task=task, experiment=e)
            row += [_fmt(s["time_per_assembly_s"], ".2f"), _pct(s["success_rate"])] if s else ["-", "-"]
        rows.append(row)
    return [groups, cols], rows


def text_table(header: list[list[str]] | list[str], rows: list[list[str]]) -> str:
    """Fixed-width text table for the terminal; a grouped header gets a line of group titles, each
    written once over its first column."""
    grouped = bool(header) and isinstance(header[0], list)
    groups, cols = (header[0], header[1]) if grouped else ([], header)
    widths = [max(len(x) for x in col) for col in zip(cols, *rows)]
    if grouped and not any(cols[:1]):  # the row-label column is named by its group title
        widths[0] = max(widths[0], len(groups[0]))
    fmt = lambda cells: "  ".join(c.ljust(w) for c, w in zip(cells, widths)).rstrip()
    lines = []
    if grouped:
        line, pos = "", 0
        for i, (g, w) in enumerate(zip(groups, widths)):
            if g and (i == 0 or g != groups[i - 1]):
                line = line.ljust(pos) + g + " "
            pos += w + 2
        lines.append(line.rstrip())
    lines += [fmt(cols), "  ".join("-" * w for w in widths)] + [fmt(r) for r in rows]
    return "\n".join(lines)


def _unique(items: list[str]) -> list[str]:
    return list(dict.fromkeys(items))


def _find(results: list[dict], **match) -> dict | None:
    for r in results:
        if all(r[k] == v for k, v in match.items()):
            return r["summary"]
    return None


# ---------------------------------------------------------------------------------------- outputs

def trial_rows(result: dict, records: dict[str, np.ndarray], control_dt: float) -> list[dict]:
    """One CSV row per trial of one evaluation."""
    n = records["success"].shape[0]
    rows = []
    for i in range(n):
        outcome = next(o for o in OUTCOMES if records[o][i]) if any(records[o][i] for o in OUTCOMES) \
            else "timeout"
        row = {"label": result["label"], "run": result.get("run") or "", "task": result["task"],
               "experiment": result["experiment"], "trial": i, "outcome": outcome,
               "steps": int(records["length"][i]),
               "time_s": round(float(records["length"][i]) * control_dt, 6),
               "return": float(records["return"][i])}
        if "nan_action_steps" in records:
            row["nan_action_steps"] = int(records["nan_action_steps"][i])
        if "seed" in records:
            row["seed"] = int(records["seed"][i])
        for k in ("hole_x", "hole_y", "hole_z", "hole_tilt_deg", "max_force_rate", "max_torque_rate",
                  "final_lateral_error", "final_orientation_error", "final_depth"):
            row[k] = float(records[k][i])
        for k, v in records.items():
            if k.startswith("sum/reward/"):
                row["return/" + k[len("sum/reward/"):]] = float(v[i])
        rows.append(row)
    return rows


def write_outputs(out_dir: str, results: list[dict], trial_table: list[dict], meta: dict,
                  experiments: list[int], with_table6: bool = True) -> dict[str, str]:
    """eval.json (every figure with its config and checkpoint), eval.md, trials.csv."""
    import csv

    os.makedirs(out_dir, exist_ok=True)
    paths = {k: os.path.join(out_dir, k) for k in ("eval.json", "eval.md", "trials.csv")}
    with open(paths["eval.json"], "w") as f:
        json.dump({**meta, "results": results}, f, indent=2, default=_json_default)
    with open(paths["eval.md"], "w") as f:
        f.write(report_markdown(results, experiments, with_table6=with_table6))
    fields = _unique([k for row in trial_table for k in row])
    with open(paths["trials.csv"], "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(trial_table)
    return paths


EVAL_FILES = ("eval.json", "eval.md", "trials.csv")


def default_out_dir(run_dirs: list[str], with_expert: bool = False, root: str = "runs/eval") -> str:
    """A folder for a new evaluation that does not exist yet: ``root/<names>_<date-time>``, the
    names those of the run directories (and ``expert``), never one that already holds an eval."""
    names = [os.path.basename(os.path.normpath(d)) for d in run_dirs] + (["expert"] if with_expert else [])
    base = os.path.join(root, f"{'+'.join(names) or 'expert'}_{time.strftime('%Y%m%d-%H%M%S')}")
    out, n = base, 1
    while os.path.exists(out):  # two evaluations started within a second
        n += 1
        out = f"{base}_{n}"
    return out


def check_out_dir(out_dir: str, overwrite: bool = False) -> str | None:
    """Why ``out_dir`` must not receive an evaluation (one line starting with its path), or None.
    An earlier evaluation there is only replaced with ``overwrite``."""
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        return f"{out_dir} is a file, not a directory"
    found = [n for n in EVAL_FILES if os.path.exists(os.path.join(out_dir, n))]
    if found and not overwrite:
        return (f"{out_dir} already holds an evaluation ({', '.join(found)}): pass --overwrite to "
                "replace it, or another --out")
    probe = out_dir
    while not os.path.exists(probe):
        probe = os.path.dirname(probe) or "."
    if not os.access(probe, os.W_OK):
        return f"{out_dir} is not writable"
    return None


def report_markdown(results: list[dict], experiments: list[int], with_table6: bool = True) -> str:
    """eval.md: Table 4 per experiment, Table 6 per task (with ``with_table6``), failure reasons."""
    parts = []
    for e in experiments:
        header, rows = table4(results, experiment=e)
        parts.append(f"## Table 4 layout: assembly results, experiment {e}\n\n"
                     f"{markdown_table(header, rows)}\n")
    if with_table6:
        for task in ("square", "round"):
            if any(r["task"] == task for r in results):
                header, rows = table6(results, task=task)
                parts.append(f"## Table 6 layout: generalization experiments, {task} hole\n\n"
                             f"{markdown_table(header, rows)}\n")
    header, rows = failure_table(results)
    parts.append(f"## Collisions and failure reasons (trial counts)\n\n{markdown_table(header, rows)}\n")
    parts.append("Time per assembly: mean simulated time (steps x ΔT) of the successful trials; "
                 "standard deviation over those trials. A trial is one env's first episode.\n")
    return "\n".join(parts)


def report_text(results: list[dict], experiments: list[int], with_table6: bool = True) -> str:
    """The same tables as :func:`report_markdown`, fixed-width for a terminal."""
    parts = []
    for e in experiments:
        header, rows = table4(results, experiment=e)
        parts.append(f"Table 4 layout (experiment {e}):\n{text_table(header, rows)}")
    if with_table6:
        for task in ("square", "round"):
            if any(r["task"] == task for r in results):
                header, rows = table6(results, task=task)
                parts.append(f"Table 6 layout ({task} hole):\n{text_table(header, rows)}")
    header, rows = failure_table(results)
    parts.append(f"Collisions and failure reasons:\n{text_table(header, rows)}")
    return "\n\n".join(parts)


def _json_default(obj):
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if dataclasses.is_dataclass(obj):
        return dataclasses.asdict(obj)
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


def config_dict(config: EnvConfig) -> dict:
    return dataclasses.asdict(config)


# ------------------------------------------------------------------------------------ policies

@dataclasses.dataclass(frozen=True)
class LoadedRun:
    """A trained policy restored from a run directory (actor parameters only)."""

    run_dir: str
    """The run directory (holds config.json and checkpoints/)."""

    label: str
    """Row/legend label: the paper's name of the run's algorithm, or the directory name."""

    train_config: Any
    """The run's ``TrainConfig``."""

    step: int
    """Checkpoint step (chunks run) the parameters come from."""

    actor_params: Any
    """Actor parameters; with several seeds a leading seed axis."""

    num_seeds: int
    """Seeds trained side by side in the run (1 for a plain run)."""

    model: Any
    """``algorithms.Model`` of the run (its ``policy(params, obs)`` is the deterministic actor)."""

    def policy(self, seed_index: int = 0) -> Policy:
        """The deterministic actor of one seed: ``a = π(o)``, no exploration noise."""
        params = self.actor_params
        if self.num_seeds > 1:
            params = jax.tree.map(lambda x: x[seed_index], params)
        params = jax.tree.map(jnp.asarray, params)
        return obs_policy(lambda obs: self.model.policy(params, obs))


def run_label(config_json: dict | None, run_dir: str) -> str:
    """The paper's name for a run's algorithm (config.json), else the directory's name."""
    algo = ((config_json or {}).get("config") or {}).get("algo")
    if algo:
        return display_name(str(algo))
    return os.path.basename(os.path.normpath(run_dir))


def read_run_config(run_dir: str) -> dict:
    """``run_dir/config.json`` as written by train.py (``{"preset", "config"}``)."""
    path = os.path.join(run_dir, "config.json")
    if not os.path.isdir(run_dir):
        raise EvalError(f"checkpoint {run_dir!r}: no such run directory")
    if not os.path.exists(path):
        raise EvalError(f"checkpoint {run_dir!r}: no config.json (not a train.py run directory)")
    try:
        with open(path) as f:
            data = json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        raise EvalError(f"checkpoint {run_dir!r}: unreadable config.json ({e})") from None
    if not isinstance(data, dict) or not isinstance(data.get("config"), dict):
        raise EvalError(f"checkpoint {run_dir!r}: config.json has no 'config' object")
    return data


def load_run(run_dir: str, step: int | None = None, env=None,
             warn: Callable[[str], None] | None = None) -> LoadedRun:
    """Restore the actor of a train.py run (``run_dir/checkpoints``, orbax) for evaluation on CPU.

    Only the actor's online parameters are read (a partial restore), so a GPU run's replay buffer
    and env states never have to fit in memory here. They come back as numpy arrays, which does not
    depend on the device layout the run was saved from. Raises :class:`EvalError` (one line) for a
    missing or incompatible checkpoint.

    The parameters are checked against the checksums saved with them and for NaN / inf. Without
    ``step``, a latest step that fails is reported through ``warn`` (one line) and the newest one
    that passes is used. A ``step`` asked for by number must be intact, but may hold non-finite
    parameters (with a warning): evaluating it shows what such an actor does (``nan_action``).
    """
    warn = warn or (lambda text: print(f"warning: {text}", file=sys.stderr))
    data = read_run_config(run_dir)
    try:
        from mjx_assembly.algorithms import layout_for_env, make_model
        from mjx_assembly.training import TrainConfig, build_env
    except ImportError as e:  # the trainer is another module; say what is missing
        raise EvalError(f"cannot load checkpoints: trainer modules unavailable ({e})") from None
    try:
        train_config = TrainConfig.from_dict(data["config"])
    except (ConfigError, TypeError, ValueError) as e:
        raise EvalError(f"checkpoint {run_dir!r}: config.json does not match this version's "
                        f"TrainConfig ({_one_line(e)})") from None
    ckpt_dir = os.path.join(os.path.abspath(run_dir), "checkpoints")
    if not os.path.isdir(ckpt_dir):
        raise EvalError(f"checkpoint {run_dir!r}: no checkpoints/ directory")
    env = env or build_env(train_config)
    model = make_model(train_config, layout_for_env(train_config.algo, env), env.obs_size, env.action_size)
    num_seeds = train_config.num_seeds

    import orbax.checkpoint as ocp

    manager = ocp.CheckpointManager(ckpt_dir)
    try:
        steps = list(manager.all_steps())
        if not steps:
            raise EvalError(f"checkpoint {run_dir!r}: checkpoints/ holds no checkpoint")
        if step is not None and step not in steps:
            raise EvalError(f"checkpoint {run_dir!r}: no step {step} (has {sorted(steps)})")
        abstract = jax.eval_shape(model.init, jax.random.PRNGKey(0)).actor.params
        if num_seeds > 1:
            abstract = jax.tree.map(lambda x: jax.ShapeDtypeStruct((num_seeds,) + x.shape, x.dtype),
                                    abstract)
        candidates = [step] if step is not None else sorted(steps, reverse=True)
        for i, s in enumerate(candidates):
            try:
                params = _restore_actor(manager, ckpt_dir, s, abstract, allow_nonfinite=step is not None,
                                        warn=warn)
                step = s
                break
            except CheckpointError as e:
                if step is not None:
                    raise EvalError(f"checkpoint {run_dir!r}: {e}") from None
                later = (f"using step {candidates[i + 1]} instead" if i + 1 < len(candidates)
                         else "no older step")
                warn(f"checkpoint {run_dir!r}: {e}; {later}")
        else:
            raise EvalError(f"checkpoint {run_dir!r}: no intact checkpoint (steps "
                            f"{', '.join(map(str, candidates))} all failed)")
    finally:
        manager.close()
    # Orbax restores a partial tree without checking shapes against the target: check here, so a
    # checkpoint of another observation layout fails clearly instead of inside the first matmul.
    want = [tuple(x.shape) for x in jax.tree.leaves(abstract)]
    got = [tuple(np.shape(x)) for x in jax.tree.leaves(params)]
    if jax.tree.structure(abstract) != jax.tree.structure(params) or want != got:
        diff = next(((g, w) for g, w in zip(got, want) if g != w), (len(got), len(want)))
        raise EvalError(f"checkpoint {run_dir!r} step {step}: actor does not match the run's config "
                        f"(saved {diff[0]} vs expected {diff[1]}; was config.json edited?)")
    return LoadedRun(run_dir=run_dir, label=run_label(data, run_dir), train_config=train_config,
                     step=int(step), actor_params=params, num_seeds=num_seeds, model=model)


def _restore_actor(manager, ckpt_dir: str, step: int, abstract, allow_nonfinite: bool,
                   warn: Callable[[str], None]):
    """The actor parameters of one step (numpy), checked: :class:`CheckpointError` if it fails."""
    import orbax.checkpoint as ocp

    from mjx_assembly.checkpointing import quiet_closed_loop_callbacks, verify

    item = {"actor": {"params": abstract}}
    restore_args = jax.tree.map(lambda _: ocp.RestoreArgs(restore_type=np.ndarray), item)
    # A policy exported before checksums existed, or one of the shipped ones, has no meta item.
    with_meta = os.path.isdir(os.path.join(ckpt_dir, str(step), "meta"))
    items = {"state": ocp.args.PyTreeRestore(item=item, restore_args=restore_args, partial_restore=True)}
    if with_meta:
        items["meta"] = ocp.args.JsonRestore()
    quiet_closed_loop_callbacks()
    try:
        out = manager.restore(step, args=ocp.args.Composite(**items))
    except Exception as e:  # orbax raises many kinds; all mean "not this policy"
        raise CheckpointError(f"step {step}: cannot restore the actor ({_one_line(e)})") from None
    meta = out["meta"] if with_meta else {}
    if not isinstance(meta, dict):
        raise CheckpointError(f"step {step}: unreadable meta record")
    try:
        verify(step, out["state"], meta, finite_prefixes=("actor/",))
    except CheckpointError as e:
        if not (allow_nonfinite and "non-finite" in str(e)):
            raise
        warn(f"{e}: evaluating it as asked (its non-finite actions count as nan_action)")
    return out["state"]["actor"]["params"]


def expert_policy(env) -> Policy:
    """The scripted expert (deterministic Cartesian servo, ``mjx_assembly.expert``)."""
    from mjx_assembly.expert import make_expert

    return make_expert(env)


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return (text[:300] + "...") if len(text) > 300 else text or type(e).__name__
