"""Deterministic rollouts of the paper's assembly tests (Sec 4.4) and generalization experiments
(Sec 5.3).

A *trial* is the first episode of one env. Every trial runs in parallel: the rollout is a jitted
``lax.scan`` over ``chunk_steps`` env steps of all trials at once (``vmap``), repeated from the host
until every trial has finished its first episode or the step limit is reached. The env resets
finished episodes by itself; the rollout freezes a trial's record at its first ``done`` and ignores
whatever the env runs afterwards, so an auto-reset episode never leaks into the statistics.

The policy is deterministic: a trained actor's output as is (no exploration noise), or the scripted
expert. A policy here is ``policy(state) -> action`` on one unbatched env ``State``; the rollout
vmaps it. ``obs_policy`` wraps a function of the observation alone (what a trained actor sees).
An :class:`ActorPolicy` keeps its parameters apart from its function: the compiled rollout takes
them as an argument, so one compile serves every seed of a run, and every run whose actor has the
same structure (the persistent compilation cache recognizes the program).
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mjx_assembly.console import RolloutProgress
from mjx_assembly.eval.config import EvalConfig
from mjx_assembly.names import OUTCOMES, REWARD_TERMS

Policy = Callable[[Any], jax.Array]
"""``policy(state) -> action[6]`` for one unbatched env state (vmapped by the rollout)."""


def obs_policy(fn: Callable[[jax.Array], jax.Array]) -> Policy:
    """A policy of the observation alone (``fn(obs[S]) -> action[6]``) as a state policy."""
    return lambda state: fn(state.obs)


class ActorPolicy(NamedTuple):
    """``apply(params, obs[S]) -> action[6]`` and the ``params`` it runs with: a state policy whose
    parameters the rollout passes to its compiled program instead of baking them in."""

    apply: Callable[[Any, jax.Array], jax.Array]
    params: Any

    def __call__(self, state) -> jax.Array:
        return self.apply(self.params, state.obs)


class StatePolicy(NamedTuple):
    """``apply(params, state) -> action[6]`` and its ``params``: as :class:`ActorPolicy`, for a
    policy that reads the whole state (the scripted expert, ``env.expert.make_expert_apply``)."""

    apply: Callable[[Any, Any], jax.Array]
    params: Any

    def __call__(self, state) -> jax.Array:
        return self.apply(self.params, state)


def _split(policy: Policy) -> tuple[Callable[[Any, Any], jax.Array], Any]:
    """(``act(params, state)``, params) of any policy; a plain one has no parameters (None)."""
    if isinstance(policy, ActorPolicy):
        return lambda params, state: policy.apply(params, state.obs), policy.params
    if isinstance(policy, StatePolicy):
        return policy.apply, policy.params
    return lambda params, state: policy(state), None


def _hole_tilt(hole_rot: jax.Array) -> jax.Array:
    """Angle between the hole axis and the world vertical, rad."""
    return jnp.arccos(jnp.clip(hole_rot[2, 2], -1.0, 1.0))


def reset_inputs(env, keys: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """``env.reset_inputs`` over a batch of keys: reset keys, hole positions ``[N, 3]`` and
    quaternions ``[N, 4]``.

    Drawn apart from the rollout so that one compiled rollout serves every experiment: the
    experiments differ only in the range of the hole poses (Sec 5.3), and the physics model does
    not depend on them (the hole is a mocap body placed per state).
    """
    return jax.jit(jax.vmap(env.reset_inputs))(keys)


def make_rollout(env, policy: Policy, chunk_steps: int, record: bool = False):
    """``(init(*reset_inputs(env, keys), limit) -> carry, run_chunk(carry, params) -> (carry,
    trace))``, both jitted and batched over trials; ``limit[trials]`` is each trial's step limit,
    an input so that one compile serves every limit; ``params`` are those of ``policy`` or of
    another policy with the same function (``ActorPolicy``, ``StatePolicy``), None for a policy
    without them.

    ``carry = (env_states, records)``. ``records`` per trial: ``active`` (first episode still
    running), the outcome flags, ``length`` (steps of the first episode), ``return``, the sum of each
    reward term, the largest force and torque rates seen, the final tracking errors, and the hole
    pose the trial was given. With ``record`` the chunk also returns a per-step trace (joint angles,
    hole pose, reward terms, force/torque rates) for videos.
    """
    terms = [f"reward/{t}" for t in REWARD_TERMS]
    act, _ = _split(policy)

    def init_one(key, hole_pos, hole_quat, limit, reset_args):
        # Optional per-trial ``reset_with_hole`` inputs (a robustness grid's pose error sizes):
        # data, so one compile serves every value.
        state = env.reset_with_hole(key, hole_pos, hole_quat, **reset_args)
        zero = jnp.zeros((), jnp.float32)
        rec = {
            "active": jnp.ones((), bool),
            "t": jnp.zeros((), jnp.int32),
            "limit": jnp.asarray(limit, jnp.int32),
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
        if "pose_error" in state.info:
            rec["pose_error_mm"] = state.info["pose_error"][0] * 1e3
            rec["pose_error_deg"] = jnp.degrees(state.info["pose_error"][2])
        return state, rec

    def step_one(carry, params):
        state, rec = carry
        action = act(params, state)
        nxt = env.step(state, action)
        m = nxt.metrics
        # A trial is live until its first episode ends; steps past the limit count for nothing.
        live = rec["active"] & (rec["t"] < rec["limit"])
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
        hit_limit = live & ~done & (new["t"] >= rec["limit"])
        new["timeout"] = rec["timeout"] | truncated | hit_limit
        new["active"] = live & ~done & ~hit_limit
        trace = None
        if record:
            # On the done step the env has already reset itself; show the last pre-step pose then.
            qpos = jnp.where(done, state.data.qpos, nxt.data.qpos)
            trace = {
                "live": live,
                "qpos": qpos,
                # The servo targets of the same step: the encoders' pose against them is the
                # servos' tracking error (and, in admittance, the compliance offset).
                "target": jnp.where(done, state.info["target"], nxt.info["target"]),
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

    batched_step = jax.vmap(step_one, in_axes=(0, None))

    def run_chunk(carry, params):
        return jax.lax.scan(lambda c, _: batched_step(c, params), carry, None, length=chunk_steps)

    options = env.compiler_options
    return (jax.jit(jax.vmap(init_one), compiler_options=options),
            jax.jit(run_chunk, compiler_options=options))


def rollout(env, policy: Policy, keys: jax.Array, max_steps: int, chunk_steps: int = 25,
            record: bool = False, compiled=None, hole_env=None,
            on_chunk: Callable[[int], None] | None = None,
            reset_args: dict[str, jax.Array] | None = None) -> tuple[dict[str, np.ndarray], dict | None]:
    """Run every trial's first episode; per-trial records (numpy) and, with ``record``, traces.

    Traces are ``[trials, steps, ...]`` arrays plus ``live[trials, steps]`` (the step belongs to
    the trial's first episode). ``compiled`` reuses a ``make_rollout`` pair across calls (made for
    ``policy`` or for a policy of the same function, whose parameters ``policy`` replaces); hole
    poses come from ``hole_env`` (another experiment's env of the same task), else from ``env``.
    ``on_chunk(steps)`` is called after each scan of ``chunk_steps`` steps, and once more with the
    steps skipped when every trial ends early. ``reset_args``: per-trial ``reset_with_hole``
    inputs by name, ``[trials, ...]`` each (e.g. ``pose_error`` ``[trials, 4]``, each trial's hole
    pose error size, else the env's own; or the curriculum's ``difficulty`` and ``paper_prob``, to
    start from its levels).
    """
    init, run_chunk = compiled or make_rollout(env, policy, chunk_steps, record)
    params = _split(policy)[1]
    args = {k: jnp.asarray(v) for k, v in (reset_args or {}).items()}
    limit = jnp.full((keys.shape[0],), max_steps, jnp.int32)
    carry = init(*reset_inputs(hole_env or env, keys), limit, args)
    traces = []
    steps = 0
    while steps < max_steps:
        carry, trace = run_chunk(carry, params)
        steps += chunk_steps
        if record:
            traces.append(jax.device_get(trace))
        finished = not bool(jnp.any(carry[1]["active"]))
        if on_chunk is not None:
            on_chunk(chunk_steps + (-(-max_steps // chunk_steps) * chunk_steps - steps if finished else 0))
        if finished:
            break
    records = {k: np.asarray(v) for k, v in jax.device_get(carry[1]).items()}
    records.pop("active"), records.pop("t"), records.pop("limit")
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
    return make_rollout(env, policy, config.chunk_steps)


def evaluate_policy(env, policy: Policy, config: EvalConfig, hole_env=None,
                    compiled=None, progress: str | None = None,
                    pose_error: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per-trial records of ``config.trials`` trials (batched by ``config.batch_trials``).

    ``hole_env``: draw the hole poses from this env's experiment instead of ``env``'s, so the
    rollout compiled for ``env`` (pass it back as ``compiled``, from :func:`compile_rollout`) runs
    every experiment: four experiments cost one compile instead of four. ``progress``: a label to
    show a compile line and a progress bar under (an MJX rollout compiles for about a minute on a
    CPU, silently otherwise). ``pose_error`` ``[trials, 4]``: per-trial hole pose error sizes.
    """
    max_steps = config.max_steps or env.config.max_episode_steps
    keys = jax.random.split(jax.random.PRNGKey(config.seed), config.trials)
    batch = min(config.batch_trials or config.trials, config.trials)
    compiled = compiled or compile_rollout(env, policy, config)
    bar = None
    if progress is not None:
        batches = -(-config.trials // batch)
        # jax.jit compiles on the first call; a function that has run before has a cache entry.
        fresh = getattr(compiled[1], "_cache_size", lambda: 0)() == 0
        bar = RolloutProgress(progress, batches * -(-max_steps // config.chunk_steps) * config.chunk_steps,
                              compiling=fresh)
    parts = []
    try:
        for start in range(0, config.trials, batch):
            chunk = keys[start:start + batch]
            sizes = None if pose_error is None else jnp.asarray(pose_error[start:start + batch], jnp.float32)
            pad = batch - chunk.shape[0]
            if pad:  # one compiled shape: pad the last batch with repeats, dropped below
                chunk = jnp.concatenate([chunk, jnp.repeat(chunk[-1:], pad, axis=0)])
                if sizes is not None:
                    sizes = jnp.concatenate([sizes, jnp.repeat(sizes[-1:], pad, axis=0)])
            records, _ = rollout(env, policy, chunk, max_steps, config.chunk_steps, compiled=compiled,
                                 hole_env=hole_env, on_chunk=bar.update if bar else None,
                                 reset_args=None if sizes is None else {"pose_error": sizes})
            parts.append({k: v[:batch - pad] for k, v in records.items()})
    finally:
        if bar is not None:
            bar.close()
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
