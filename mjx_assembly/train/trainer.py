"""The jit-able training chunk.

``make_train(config, env)`` returns two pure functions, ``init(key) -> LearnerState`` and
``run_chunk(LearnerState) -> (LearnerState, chunk_metrics)``. A chunk is a ``lax.scan`` over
``steps_per_chunk`` vector steps, each of which steps all envs, writes their transitions into the
on-device replay buffer and runs ``updates_per_step`` gradient updates; nothing leaves the device
inside a chunk. The caller applies ``jax.jit`` (and shardings, ``train.distributed``) and runs
the host loop between chunks (logging, progress, checkpoints: ``commands.train``).

Multi-device: the learner state keeps the env axis E explicit and leading in the env
state and second in the replay (``[T, E, ...]``), so a ``jax.sharding.Mesh`` with a data axis can
shard both over E and replicate the parameters; the update is written on a global batch, so
under ``jit`` with those shardings XLA inserts the gradient reduction.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from mjx_assembly.agents import replay
from mjx_assembly.agents.algorithms import Nets, layout_for_env, make_model
from mjx_assembly.agents.types import Counters, LearnerState, Transition
from mjx_assembly.env import uncertainty
from mjx_assembly.env.expert import ExpertConfig, make_expert
from mjx_assembly.names import EPISODE_ENDS
from mjx_assembly.train.config import TrainConfig



# --- the chunk -------------------------------------------------------------------------------------

# Bands of the curriculum's start level u (0: deepest in the bore, 0.5: 30 mm above the entrance,
# 1: the paper's start) whose success is logged apart: the chunk's overall rate hides where the
# frontier fails.
LEVEL_BANDS = ((0.0, 0.25), (0.25, 0.5), (0.5, 0.75), (0.75, 1.0))
LEVEL_SUCCESS = "level_success_rate"


def _level_sums(mask: jax.Array, m: dict[str, jax.Array]) -> dict[str, jax.Array]:
    """Finished episodes and successes per band of start level, of the envs in ``mask``."""
    out = {}
    for i, (lo, hi) in enumerate(LEVEL_BANDS):
        level = m["start_level"]
        inside = mask * ((level >= lo) & ((level < hi) | (hi >= 1.0))).astype(jnp.float32)
        out[f"level{i}_finished"] = jnp.sum(inside)
        out[f"level{i}_success_sum"] = jnp.sum(inside * m["success"])
    return out


def _per(count: jax.Array) -> Callable[[jax.Array], jax.Array]:
    """``v -> v / count``, NaN in a chunk where no episode of that group finished."""
    return lambda v: jnp.where(count > 0, v / jnp.maximum(count, 1), jnp.nan)


def next_difficulty(difficulty: jax.Array, finished: jax.Array, successes: jax.Array,
                    config: TrainConfig) -> jax.Array:
    """The start-state curriculum's difficulty after one chunk in which ``finished`` curriculum
    episodes (paper starts left out) ended, ``successes`` of them assembled: up by
    ``curriculum_step`` at a rate of ``curriculum_promote`` or more, down below
    ``curriculum_demote``, unchanged with fewer than ``curriculum_min_episodes`` episodes; within
    [0, ``curriculum_top_difficulty``]."""
    rate = successes / jnp.maximum(finished, 1)
    step = config.curriculum_step * (finished >= config.curriculum_min_episodes)
    return jnp.clip(difficulty + step * ((rate >= config.curriculum_promote).astype(jnp.float32)
                                         - (rate < config.curriculum_demote)),
                    0.0, config.env.curriculum_top_difficulty)


def _outcome_keys(env_metrics: dict) -> list[str]:
    return [k for k in EPISODE_ENDS if k in env_metrics]


def _group_sums(prefix: str, finished: jax.Array, env_metrics: dict) -> dict:
    """One vector step's sums over the episodes a group of envs just finished (``finished``:
    ``[E]`` 0/1), keyed ``<prefix>_finished`` and ``<prefix>_<metric>_sum``."""
    sums = {f"{prefix}_finished": jnp.sum(finished)}
    for k in ("episode_return", "episode_length", "success", "collision"):
        if k in env_metrics:
            sums[f"{prefix}_{k}_sum"] = jnp.sum(finished * env_metrics[k])
    return sums


def _group_rates(prefix: str, total: dict) -> dict:
    """A chunk's ``_group_sums`` → ``<prefix>_episodes_this_chunk``, ``_mean_episode_return``,
    ``_episode_length`` and ``_<outcome>_rate`` (NaN where the group finished no episode)."""
    finished = total[f"{prefix}_finished"]
    per = _per(finished)
    names = {"episode_return": "mean_episode_return", "episode_length": "episode_length",
             "success": "success_rate", "collision": "collision_rate"}
    return {f"{prefix}_episodes_this_chunk": finished,
            **{f"{prefix}_{name}": per(total[f"{prefix}_{k}_sum"])
               for k, name in names.items() if f"{prefix}_{k}_sum" in total}}


def make_updates(config: TrainConfig, model, sample_fn: Callable = replay.sample
                 ) -> Callable[[Nets, Any, jax.Array, jax.Array], tuple[Nets, dict]]:
    """``updates(nets, replay_state, key, first_update) -> (nets, mean update metrics)``: the
    ``config.updates_per_step`` sample-and-update steps of one vector step, scanned (not jitted).
    ``first_update`` numbers the first of them (the policy delay counts updates)."""

    def updates(nets: Nets, rb, key: jax.Array, first_update: jax.Array) -> tuple[Nets, dict]:
        def one(nets, inp):
            k, j = inp
            k_sample, k_update = jax.random.split(k)
            batch = sample_fn(rb, k_sample, config.batch_size, config.env.gamma, config.n_step)
            if config.reward_scale != 1.0:
                batch = batch._replace(reward=batch.reward * config.reward_scale,
                                       local_rewards=batch.local_rewards * config.reward_scale)
            return model.update(nets, batch, k_update, first_update + j)

        keys = jax.random.split(key, config.updates_per_step)
        nets, metrics = jax.lax.scan(one, nets, (keys, jnp.arange(config.updates_per_step)))
        return nets, jax.tree.map(jnp.mean, metrics)

    return updates


def make_train(config: TrainConfig, env, sample_fn: Callable = replay.sample
               ) -> tuple[Callable[[jax.Array], LearnerState],
                          Callable[[LearnerState], tuple[LearnerState, dict]]]:
    """Pure ``init(key)`` and ``run_chunk(state)`` for ``config`` on ``env`` (not jitted).

    ``sample_fn`` has ``replay.sample``'s signature; the data-parallel trainer passes one that draws
    each device's share of the batch from its own replay shard.

    With ``config.num_seeds > 1`` both are vmapped over a leading seed axis of the learner state
    and every chunk metric gets that axis too.
    """
    layout = layout_for_env(config.agent.algo, env)
    obs_size, action_size = int(env.obs_size), int(env.action_size)
    model = make_model(config.agent, layout, obs_size, action_size)
    num_envs = config.num_envs
    warmup = config.warmup_vector_steps
    # Static per-env roles: 1 for envs driven by the scripted expert, 0 for the learner's.
    expert_env = jnp.asarray(np.arange(num_envs) < config.num_expert_envs, jnp.float32)
    learner_env = 1.0 - expert_env
    # Noise-free actor envs (greedy_fraction), the last ones; a subset of the learner's.
    greedy_env = jnp.asarray(np.arange(num_envs) >= num_envs - config.num_greedy_envs, jnp.float32)
    # Env groups with their own chunk metrics (learner_*, greedy_*) beside the all-env ones.
    env_groups = {"learner": learner_env, **({"greedy": greedy_env} if config.num_greedy_envs else {})}
    noise_scale = jnp.asarray(exploration_scales(config), jnp.float32)[:, None]
    env_config = getattr(env, "config", None)
    if env_config is not None and env_config != config.env:
        raise ValueError("the env was built from another EnvConfig than the run's (make_env(config.env))")
    # Envs without a config (test doubles) have no start-state curriculum.
    curriculum = env_config is not None and env_config.start_curriculum
    averaging = config.actor_average_rate > 0
    if config.uses_expert:
        expert_policy = jax.vmap(make_expert(env, ExpertConfig(
            align_position=config.expert_align_position, align_angle=config.expert_align_angle)))
    else:
        expert_policy = None

    def transition_of(obs, action, state, expert_action=None) -> Transition:
        info = state.info
        return Transition(obs=obs, action=action, reward=state.reward,
                          local_rewards=info["local_rewards"], next_obs=info["next_obs"],
                          terminated=info["terminated"], done=state.done, expert_action=expert_action)

    def init_one(key: jax.Array) -> LearnerState:
        k_net, k_env, k_run = jax.random.split(key, 3)
        nets = model.init(k_net)
        if curriculum:
            # The noise-free envs always start at the paper's pose: their success is what eval.py
            # measures, whatever the curriculum's difficulty.
            paper_prob = jnp.where(greedy_env > 0, 1.0, env.config.curriculum_paper_prob)
            env_state = jax.vmap(lambda k, p: env.reset_with_hole(
                *env.reset_inputs(k), difficulty=jnp.float32(0.0), paper_prob=p))(
                    jax.random.split(k_env, num_envs), paper_prob)
        else:
            env_state = jax.vmap(env.reset)(jax.random.split(k_env, num_envs))
        # Shapes of one transition, without running a step.
        zeros = jnp.zeros((num_envs, action_size))
        example = jax.eval_shape(
            lambda s: transition_of(s.obs, zeros, jax.vmap(env.step)(s, zeros),
                                    zeros if config.uses_expert else None),
            env_state)
        example = jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), example)
        counters = Counters(vector_steps=jnp.int32(0), updates=jnp.int32(0), chunks=jnp.int32(0),
                            episodes=jnp.int32(0), return_sum=jnp.float32(0.0))
        return LearnerState(actor=nets.actor, global_critic=nets.global_critic,
                            local_critic=nets.local_critic,
                            replay=replay.init(example, config.replay_slots), env_state=env_state,
                            noise_state=jnp.zeros((num_envs, action_size), jnp.float32),
                            key=k_run, counters=counters,
                            actor_average=nets.actor.params if averaging else None)

    def explore(ls: LearnerState, obs, key, expert_action):
        k_noise, k_rand, k_expert = jax.random.split(key, 3)
        eps = jax.random.normal(k_noise, (num_envs, action_size))
        if config.noise_type == "ou":
            noise = ls.noise_state * (1.0 - config.ou_theta) + noise_scale * eps
        else:
            noise = noise_scale * eps
        action = jnp.clip(model.policy(ls.actor.params, obs) + noise, -1.0, 1.0)
        random_action = jax.random.uniform(k_rand, (num_envs, action_size), minval=-1.0, maxval=1.0)
        action = jnp.where(ls.counters.vector_steps < warmup, random_action, action)
        if config.num_expert_envs > 0:
            # Expert envs follow the expert (plus its own noise) from the first step, warm-up included.
            guided = jnp.clip(expert_action + config.expert_noise
                              * jax.random.normal(k_expert, expert_action.shape), -1.0, 1.0)
            action = jnp.where(expert_env[:, None] > 0, guided, action)
        return action, noise

    updates = make_updates(config, model, sample_fn)

    def step(ls: LearnerState, _):
        key, k_act, k_upd = jax.random.split(ls.key, 3)
        obs = ls.env_state.obs
        # The expert's action at the state the envs are in now: the label of this transition.
        expert_action = expert_policy(ls.env_state) if expert_policy is not None else None
        action, noise = explore(ls, obs, k_act, expert_action)
        env_state = jax.vmap(env.step)(ls.env_state, action)
        done = env_state.done
        rb = replay.add(ls.replay, transition_of(obs, action, env_state, expert_action))
        noise = noise * (1.0 - done)[:, None]  # OU restarts with every episode

        learning = ls.counters.vector_steps >= warmup
        nets = Nets(ls.actor, ls.global_critic, ls.local_critic)

        def skip(nets, rb, key, first):
            # Zeros shaped like what the update reports, whatever keys it has.
            shapes = jax.eval_shape(updates, nets, rb, key, first)[1]
            return nets, jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shapes)

        nets, losses = jax.lax.cond(learning, updates, skip, nets, rb, k_upd, ls.counters.updates)
        average = ls.actor_average
        if averaging:
            rate = config.actor_average_rate * learning.astype(jnp.float32)
            average = jax.tree.map(lambda a, p: a + rate * (p - a), average, nets.actor.params)

        m = env_state.metrics
        finished = jnp.sum(done)
        step_stats = {
            "finished": finished,
            "return_sum": jnp.sum(done * m["episode_return"]),
            "length_sum": jnp.sum(done * m["episode_length"]),
            "learning": learning.astype(jnp.float32),
            **{f"{k}_sum": jnp.sum(done * m[k]) for k in _outcome_keys(m)},
            **{k: v for prefix, mask in env_groups.items()
               for k, v in _group_sums(prefix, mask * done, m).items()},
            **({"curriculum_finished": jnp.sum(done * (1 - m["paper_start"])),
                "curriculum_success_sum": jnp.sum(done * (1 - m["paper_start"]) * m["success"]),
                "paper_finished": jnp.sum(done * m["paper_start"] * learner_env),
                "paper_success_sum": jnp.sum(done * m["paper_start"] * learner_env * m["success"]),
                **_level_sums(done * (1 - m["paper_start"]), m)}
               if curriculum else {}),
            **{k: jnp.mean(v) for k, v in m.items() if k.startswith("reward/")},
            "losses": {k: v * learning for k, v in losses.items()},
            # What the env flags as nan_action (and zeroes), counted here for any env.
            "nan_action_steps": jnp.sum(~jnp.all(jnp.isfinite(action), axis=-1)).astype(jnp.float32),
            "nonfinite_loss_steps": learning * jnp.any(jnp.stack(
                [~jnp.isfinite(v) for v in losses.values()])).astype(jnp.float32),
        }
        c = ls.counters
        counters = Counters(vector_steps=c.vector_steps + 1,
                            updates=c.updates + learning.astype(jnp.int32) * config.updates_per_step,
                            chunks=c.chunks, episodes=c.episodes + finished.astype(jnp.int32),
                            return_sum=c.return_sum + step_stats["return_sum"])
        ls = LearnerState(actor=nets.actor, global_critic=nets.global_critic,
                          local_critic=nets.local_critic, replay=rb, env_state=env_state,
                          noise_state=noise, key=key, counters=counters, actor_average=average)
        return ls, step_stats

    def run_chunk_one(ls: LearnerState) -> tuple[LearnerState, dict]:
        ls, stats = jax.lax.scan(step, ls, None, length=config.steps_per_chunk)
        ls = ls._replace(counters=ls.counters._replace(chunks=ls.counters.chunks + 1))
        total = jax.tree.map(jnp.sum, stats)
        finished = total["finished"]
        per_episode = _per(finished)
        learning_steps = jnp.maximum(total["learning"], 1)
        c = ls.counters
        out = {
            "episodes": c.episodes,
            # Multiplied by the env count on the host (chunk_row): the int32 product would wrap
            # after 2^31 env steps per seed, about 107 minutes at the toy's 335,000 steps/s.
            "vector_steps": c.vector_steps,
            "updates": c.updates,
            "episodes_this_chunk": finished,
            "mean_episode_return": per_episode(total["return_sum"]),
            "cumulative_average_return": jnp.where(c.episodes > 0, c.return_sum / jnp.maximum(c.episodes, 1),
                                                   jnp.nan),
            "episode_length": per_episode(total["length_sum"]),
        }
        for prefix in env_groups:
            out.update(_group_rates(prefix, total))
        for k in EPISODE_ENDS:
            if f"{k}_sum" in total:
                out[f"{k}_rate"] = per_episode(total[f"{k}_sum"])
        for k, v in total.items():
            if k.startswith("reward/"):
                out[k] = v / config.steps_per_chunk
        for k, v in total["losses"].items():
            out[k] = jnp.where(total["learning"] > 0, v / learning_steps, jnp.nan)
        # Counts rather than NaN values: a null loss in metrics.jsonl also means "no update yet".
        out["nan_action_steps"] = total["nan_action_steps"]
        out["nonfinite_loss_steps"] = total["nonfinite_loss_steps"]
        out["nonfinite_params"] = jnp.logical_not(jnp.all(jnp.stack([
            jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves((ls.actor, ls.global_critic, ls.local_critic))
            if jnp.issubdtype(x.dtype, jnp.inexact)]))).astype(jnp.int32)
        if curriculum:
            ls, out = _curriculum_update(ls, total, out)
        return ls, out

    def _curriculum_update(ls: LearnerState, total: dict, out: dict):
        """Move the start-state difficulty by this chunk's curriculum success (on the device)."""
        finished = total["curriculum_finished"]
        difficulty = next_difficulty(ls.env_state.info["difficulty"], finished,
                                     total["curriculum_success_sum"], config)
        info = {**ls.env_state.info, "difficulty": difficulty}
        ls = ls._replace(env_state=ls.env_state.replace(info=info))
        out = {**out, "curriculum_difficulty": jnp.mean(difficulty),
               "curriculum_episodes_this_chunk": finished,
               "curriculum_success_rate": _per(finished)(total["curriculum_success_sum"]),
               "paper_start_episodes_this_chunk": total["paper_finished"],
               "paper_start_success_rate": _per(total["paper_finished"])(total["paper_success_sum"]),
               **{f"{LEVEL_SUCCESS}/{lo:.2f}-{hi:.2f}": _per(total[f"level{i}_finished"])(
                   total[f"level{i}_success_sum"]) for i, (lo, hi) in enumerate(LEVEL_BANDS)}}
        if env_config.curriculum_pose_error > 0:
            # The share of the hole_*_error magnitudes that the next chunk's curriculum starts draw.
            out["curriculum_pose_error_scale"] = uncertainty.curriculum_error_scale(
                jnp.mean(difficulty), env_config)
        return ls, out

    if config.num_seeds == 1:
        return init_one, run_chunk_one

    def init(key: jax.Array) -> LearnerState:
        return jax.vmap(init_one)(jax.random.split(key, config.num_seeds))

    return init, jax.vmap(run_chunk_one)


def seed_key(config: TrainConfig) -> jax.Array:
    """The root PRNG key of a run (raw uint32[2], so that orbax stores it as a plain array)."""
    return jax.random.PRNGKey(config.seed)


def exploration_scales(config: TrainConfig) -> np.ndarray:
    """Exploration noise std per env, ``[num_envs]``: ``exploration_noise`` everywhere, or with
    ``exploration_noise_min`` a geometric spread over the noisy learner envs; 0 for the expert's
    envs (unused) and the greedy ones."""
    scales = np.full(config.num_envs, config.exploration_noise, np.float64)
    first, greedy = config.num_expert_envs, config.num_greedy_envs
    last = config.num_envs - greedy
    scales[:first] = 0.0
    scales[last:] = 0.0
    if config.exploration_noise_min > 0 and last - first > 1:
        scales[first:last] = np.geomspace(config.exploration_noise_min, config.exploration_noise, last - first)
    return scales


def nonfinite_report(row: dict) -> str | None:
    """What went non-finite in a chunk's row (``chunk_row``), or None: the learner diverged."""

    def seeds(key: str) -> list[int]:
        value = row.get(key) or 0
        values = value if isinstance(value, list) else [value]
        return [i for i, v in enumerate(values) if v]

    parts = []
    if seeds("nonfinite_loss_steps"):
        parts.append("losses")
    if seeds("nonfinite_params"):
        parts.append("network parameters")
    if not parts:
        return None
    bad = sorted(set(seeds("nonfinite_loss_steps")) | set(seeds("nonfinite_params")))
    where = f" (seed {', '.join(map(str, bad))})" if isinstance(row.get("nonfinite_params"), list) else ""
    return f"non-finite {' and '.join(parts)} in chunk {row['chunk']}{where}"


def chunk_row(metrics: dict, num_envs: int) -> dict:
    """Device chunk metrics → JSON-ready values (floats or lists per seed; NaN → None), with the
    chunk's ``vector_steps`` turned into ``env_steps`` (Python ints: no int32 wrap-around)."""
    row = {}
    for k, v in metrics.items():
        a = np.asarray(v)
        if k == "vector_steps":
            k, a = "env_steps", a.astype(np.int64) * num_envs
        if a.ndim == 0:
            x = a.item()
            row[k] = None if isinstance(x, float) and math.isnan(x) else x
        else:
            row[k] = [None if isinstance(x, float) and math.isnan(x) else x for x in a.tolist()]
    return row
