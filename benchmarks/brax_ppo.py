"""brax's PPO on this project's env, reward only: the peer of issue 14 goal 7.

    pip install -e ".[ppo]"            # brax 0.14.2, an optional extra
    python benchmarks/brax_ppo.py --preset gpu_rl --task square --seconds 300 --out runs/ppo_square
    python benchmarks/brax_ppo.py --preset cpu_rl --num-envs 64 --seconds 120 --out runs/ppo_cpu

PPO (``brax.training.agents.ppo``, unchanged) trains on the env the preset builds for ``train.py``:
the same observation, reward terms, episode end and start-state curriculum, with no expert anywhere.
One policy moves all six numbers of the action (PPO has no agents). The adapter is thin:

- the env auto-resets itself (``info["next_obs"]`` keeps the true next state), so it is wrapped
  once, by ``Batched`` below, in place of brax's episode and auto-reset wrappers; brax reads the
  truncation flag (``info["truncation"]``) from the env's own, so PPO's value targets stop at a
  time limit and bootstrap through nothing else;
- the start-state curriculum moves by the trainer's rule (``train.trainer.next_difficulty``) every
  ``steps_per_chunk`` vector steps, as a training chunk does; it runs inside ``Batched.step`` (with
  several devices each counts its own envs' episodes);
- brax 0.14.2 calls ``jax.device_put_replicated``, which current jax lacks (google/brax#671):
  ``_device_put_replicated`` stands in for it.

brax's periodic evaluation runs the deterministic policy from the paper's start pose on the
training hole poses (what ``train.py``'s noise-free envs measure); it gives the success curve and
the time to 90% counted from the start of this script, compiles included. Training stops at the
first evaluation after ``--seconds`` (or at ``--max-steps``). The last policy is then evaluated by
``eval.py``'s rollout on ``--eval-backend`` (default mjx), experiments 1-4 of Sec 5.3, from the
paper's start pose with the paper's success and collision tests. Writes ``OUT/progress.jsonl``
(one row per evaluation), ``OUT/result.json`` and ``OUT/params.pkl`` (the last policy; ``--restore
OUT`` evaluates it again, e.g. on another backend, into ``OUT/eval_BACKEND.json``), and prints one
summary line per experiment.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
import pickle
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_assembly.cli_fields import parse_assignments
from mjx_assembly.env.assembly import AssemblyEnv, make_env
from mjx_assembly.eval.config import EvalConfig, eval_env_config
from mjx_assembly.eval.rollout import ActorPolicy, compile_rollout, evaluate_policy
from mjx_assembly.eval.statistics import summarize
from mjx_assembly.train.config import PRESETS, TrainConfig, preset
from mjx_assembly.train.trainer import next_difficulty

try:
    from brax.training.agents.ppo import networks as ppo_networks
    from brax.training.acme import running_statistics
    from brax.training.agents.ppo import train as ppo
except ImportError:  # an optional extra; main() says how to get it
    ppo = ppo_networks = running_statistics = None


def _device_put_replicated(tree, devices):
    """``jax.device_put_replicated`` (removed from jax): a leading axis of one copy per device,
    laid out one copy on each, as ``jax.pmap`` takes its arguments."""
    mesh = jax.sharding.Mesh(np.asarray(devices), ("devices",))
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("devices"))
    return jax.tree.map(
        lambda x: jax.device_put(jnp.broadcast_to(x, (len(devices),) + jnp.shape(x)), sharding), tree)


if not hasattr(jax, "device_put_replicated"):
    jax.device_put_replicated = _device_put_replicated


class Single:
    """One unbatched env with brax's ``Env`` surface (what ``ppo.train`` reads of it)."""

    def __init__(self, env: AssemblyEnv):
        self.env = env

    reset = property(lambda self: self.env.reset)
    step = property(lambda self: self.env.step)
    observation_size = property(lambda self: int(self.env.obs_size))
    action_size = property(lambda self: int(self.env.action_size))
    backend = property(lambda self: self.env.config.backend)
    unwrapped = property(lambda self: self)


class Batched:
    """The batch of envs brax trains on: ``reset(keys[n])``, ``step(state[n], action[n, 6])``.

    Adds to ``info`` what brax's training loop reads (``truncation``, ``steps``, ``episode_done``,
    ``episode_metrics``: the finished episode's figures at its last step) and runs the curriculum.
    """

    def __init__(self, env: Single, config: TrainConfig):
        self.env = env
        self._config = config if env.env.config.start_curriculum else None

    observation_size = property(lambda self: self.env.observation_size)
    action_size = property(lambda self: self.env.action_size)
    backend = property(lambda self: self.env.backend)
    unwrapped = property(lambda self: self.env)

    def reset(self, keys: jax.Array):
        env = self.env.env
        if env.config.start_curriculum:
            state = jax.vmap(lambda k: env.reset_with_hole(*env.reset_inputs(k),
                                                           difficulty=jnp.float32(0.0)))(keys)
        else:
            state = jax.vmap(env.reset)(keys)
        zero = jnp.zeros(keys.shape[:-1], jnp.float32)
        info = {**state.info, "truncation": zero, "steps": zero, "episode_done": zero,
                "episode_metrics": self._episode_metrics(state)}
        if self._config is not None:
            info.update(curriculum_steps=zero, curriculum_finished=zero, curriculum_successes=zero)
        return state.replace(info=info)

    def step(self, state, action: jax.Array):
        inner = {k: v for k, v in state.info.items() if k not in _BRAX_INFO}
        stepped = jax.vmap(self.env.env.step)(state.replace(info=inner), action)
        info = {**stepped.info, "truncation": stepped.info["truncated"],
                "steps": stepped.metrics["episode_length"], "episode_done": stepped.done,
                "episode_metrics": self._episode_metrics(stepped)}
        if self._config is not None:
            info.update(self._curriculum_move(state.info, stepped))
        return stepped.replace(info=info)

    @staticmethod
    def _episode_metrics(state) -> dict[str, jax.Array]:
        m = state.metrics
        out = {"sum_reward": m["episode_return"], "length": m["episode_length"],
               "success": m["success"], "collision": m["collision"],
               "out_of_workspace": m["out_of_workspace"]}
        if "difficulty" in state.info:
            out["difficulty"] = state.info["difficulty"]
            out["paper_start"] = m["paper_start"]
        return out

    def _curriculum_move(self, before: dict, stepped) -> dict[str, jax.Array]:
        """The trainer's curriculum step (``train.trainer.next_difficulty``) once every
        ``steps_per_chunk`` vector steps, on the counts of the envs of this batch."""
        ones = jnp.ones_like(stepped.done)
        curriculum_done = stepped.done * (1.0 - stepped.metrics["paper_start"])
        finished = before["curriculum_finished"] + jnp.sum(curriculum_done) * ones
        successes = (before["curriculum_successes"]
                     + jnp.sum(curriculum_done * stepped.metrics["success"]) * ones)
        steps = before["curriculum_steps"] + 1.0
        move = steps >= self._config.steps_per_chunk
        difficulty = stepped.info["difficulty"]
        moved = next_difficulty(difficulty, finished, successes, self._config)
        keep = lambda x: jnp.where(move, 0.0, x)
        return {"difficulty": jnp.where(move, moved, difficulty), "curriculum_steps": keep(steps),
                "curriculum_finished": keep(finished), "curriculum_successes": keep(successes)}


_BRAX_INFO = ("truncation", "steps", "episode_done", "episode_metrics", "curriculum_steps",
              "curriculum_finished", "curriculum_successes", "eval_metrics")


class _Stop(Exception):
    """Raised from brax's progress callback once the time budget is spent."""


def deterministic_policy(make_policy, params) -> ActorPolicy:
    """The PPO policy's mode (tanh of the mean) on one observation, as eval.py's rollout takes it."""
    def apply(p, obs):
        action, _ = make_policy(p, deterministic=True)(obs, jax.random.PRNGKey(0))
        return action
    return ActorPolicy(apply=apply, params=params)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", default="gpu_rl", choices=tuple(PRESETS),
                   help="the train.py preset whose env (and curriculum rule) PPO trains on")
    p.add_argument("--task", default="square", choices=("square", "round"))
    p.add_argument("--backend", default=None, choices=("kinematic", "mjx"),
                   help="training physics (default: the preset's)")
    p.add_argument("--env", action="append", default=[], metavar="FIELD=JSON",
                   help="an EnvConfig field on top of the preset, e.g. --env max_episode_steps=150")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--seconds", type=float, default=300.0,
                   help="training stops at the first evaluation after this many seconds of the script")
    p.add_argument("--max-steps", type=float, default=2e9, help="env steps at most")
    p.add_argument("--eval-every", type=float, default=2e6, help="env steps between brax's evaluations")
    p.add_argument("--num-envs", type=int, default=4096)
    p.add_argument("--num-eval-envs", type=int, default=256)
    p.add_argument("--unroll-length", type=int, default=20)
    p.add_argument("--batch-size", type=int, default=1024)
    p.add_argument("--num-minibatches", type=int, default=16)
    p.add_argument("--updates-per-batch", type=int, default=4)
    p.add_argument("--learning-rate", type=float, default=3e-4)
    p.add_argument("--entropy-cost", type=float, default=1e-2)
    p.add_argument("--discounting", type=float, default=None, help="default: the env's gamma")
    p.add_argument("--reward-scaling", type=float, default=1.0)
    p.add_argument("--policy-layers", default="256,256,256")
    p.add_argument("--value-layers", default="256,256,256,256")
    p.add_argument("--eval-backend", default="mjx", choices=("kinematic", "mjx"))
    p.add_argument("--experiments", default="1,2,3,4")
    p.add_argument("--trials", type=int, default=256, help="per experiment; 0 skips the evaluation")
    p.add_argument("--eval-seed", type=int, default=0)
    p.add_argument("--eval-env", action="append", default=[], metavar="FIELD=JSON",
                   help="an EnvConfig field on top of each experiment's test conditions, as eval.py's --env")
    p.add_argument("--restore", default=None, metavar="DIR",
                   help="evaluate the policy an earlier run saved in DIR (params.pkl) instead of training")
    p.add_argument("--out", required=True)
    args = p.parse_args(argv)
    # The raw --env items stay in args (result.json records them as given); these are their values.
    args.env_settings = dict(parse_assignments(p, args.env, "--env"))
    args.eval_env_settings = dict(parse_assignments(p, args.eval_env, "--eval-env"))
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if ppo is None:
        sys.stderr.write("brax_ppo.py: brax is not installed: pip install -e \".[ppo]\"\n")
        return 2
    t_start = time.time()
    settings = {"task": args.task, **args.env_settings}
    if args.backend:
        settings["backend"] = args.backend
    config = preset(args.preset, **settings)
    env_config = config.env
    env = make_env(env_config)
    # brax's periodic evaluation: the paper's start pose (no curriculum) on the training hole poses.
    eval_env = make_env(env_config.without_curriculum())
    layers = lambda text: tuple(int(x) for x in text.split(","))
    network_factory = functools.partial(ppo_networks.make_ppo_networks,
                                        policy_hidden_layer_sizes=layers(args.policy_layers),
                                        value_hidden_layer_sizes=layers(args.value_layers))
    num_evals = max(2, int(args.max_steps // args.eval_every) + 1)
    os.makedirs(args.out, exist_ok=True)
    rows, latest, solved, episodes = [], {}, {}, {}

    def progress(steps: int, metrics: dict) -> None:
        # brax calls this for its training-episode log (keys "episode/...") and for each evaluation.
        wall = time.time() - t_start
        scalars = {k: float(np.asarray(v)) for k, v in metrics.items() if np.ndim(v) == 0}
        training = any(k.startswith("episode/") for k in scalars)
        if training:
            episodes.update(scalars)
        row = {"kind": "training" if training else "eval", "env_steps": int(steps),
               "wall_s": round(wall, 2), **scalars}
        with open(os.path.join(args.out, "progress.jsonl"), "a") as f:
            f.write(json.dumps(row) + "\n")
        if training:
            return
        rows.append(row)
        success = row.get("eval/episode_success", float("nan"))
        if success >= 0.9 and not solved:
            solved.update(env_steps=int(steps), wall_s=round(wall, 2))
        print(f"brax_ppo: {steps:>12,} env steps {wall:7.1f} s  noise-free success {success:.3f}  "
              f"training episodes: success {episodes.get('episode/success', float('nan')):.3f}, "
              f"difficulty {episodes.get('episode/difficulty', float('nan')):.3f}", flush=True)
        # The evaluation before the first update has no policy to keep: stopping there would leave
        # nothing to save or evaluate, so a budget shorter than the compile still trains one epoch.
        if wall >= args.seconds and latest:
            raise _Stop

    def keep_params(steps: int, make_policy, params) -> None:
        latest.update(steps=int(steps), make_policy=make_policy, params=params)
        # Saved at each evaluation: brax calls this just before each one, the last included, so a
        # run cut by its call's time limit leaves the policy of the last evaluation begun (its
        # result may not have been logged) for `--restore`; `env_steps` says which one it is.
        with open(os.path.join(args.out, "params.pkl"), "wb") as f:
            pickle.dump({"env_steps": int(steps), "params": jax.tree.map(np.asarray, params)}, f)

    if not args.restore:
        open(os.path.join(args.out, "progress.jsonl"), "w").close()
    ppo_args = dict(
        num_timesteps=int(args.max_steps), num_evals=num_evals, num_envs=args.num_envs,
        episode_length=env_config.max_episode_steps, unroll_length=args.unroll_length,
        batch_size=args.batch_size, num_minibatches=args.num_minibatches,
        num_updates_per_batch=args.updates_per_batch, learning_rate=args.learning_rate,
        entropy_cost=args.entropy_cost,
        discounting=args.discounting if args.discounting is not None else env_config.gamma,
        reward_scaling=args.reward_scaling, normalize_observations=True, seed=args.seed,
        num_eval_envs=args.num_eval_envs, deterministic_eval=True, log_training_metrics=True,
        training_metrics_steps=int(args.eval_every))
    if args.restore:
        with open(os.path.join(args.restore, "params.pkl"), "rb") as f:
            saved = pickle.load(f)
        network = network_factory((int(env.obs_size),), int(env.action_size),
                                  preprocess_observations_fn=running_statistics.normalize)
        latest.update(steps=saved["env_steps"], params=saved["params"],
                      make_policy=ppo_networks.make_inference_fn(network))
        stopped = "restored"
    else:
        try:
            ppo.train(environment=Single(env), eval_env=Single(eval_env),
                      wrap_env_fn=lambda e, **_: Batched(e, config), network_factory=network_factory,
                      progress_fn=progress, policy_params_fn=keep_params, **ppo_args)
            stopped = "max_steps"
        except _Stop:
            stopped = "seconds"
    train_s = time.time() - t_start

    policy = deterministic_policy(latest["make_policy"], latest["params"])
    evals, rollout_env, compiled = {}, None, None
    # --trials 0 skips the evaluation: a run for brax's training rate alone.
    experiments = [int(x) for x in args.experiments.split(",")] if args.trials > 0 else []
    eval_config = EvalConfig(trials=args.trials, seed=args.eval_seed) if experiments else None
    for e in experiments:
        cfg = eval_env_config(env_config.replace(backend=args.eval_backend), e).replace(
            **args.eval_env_settings)
        hole_env = make_env(cfg)
        if rollout_env is None:
            rollout_env = hole_env
            compiled = compile_rollout(rollout_env, policy, eval_config)
        t0 = time.time()
        records = evaluate_policy(rollout_env, policy, eval_config, hole_env=hole_env, compiled=compiled)
        summary = summarize(records, cfg.control_dt)
        evals[str(e)] = summary
        print(f"brax_ppo: {args.task} on {args.eval_backend}, experiment {e}: "
              f"{summary['successes']}/{summary['trials']} succeeded, collision "
              f"{summary['collision_rate']:.3f}, time per assembly {summary['time_per_assembly_s']} s "
              f"({time.time() - t0:.1f} s)", flush=True)
    result = {"preset": args.preset, "args": vars(args), "ppo": ppo_args,
              "env_config": dataclasses.asdict(env_config), "devices": [str(d) for d in jax.devices()],
              "stopped_by": stopped, "train_wall_s": round(train_s, 2), "env_steps": latest["steps"],
              "solved_90": solved or None, "last_eval": rows[-1] if rows else None,
              "eval_backend": args.eval_backend, "eval": evals}
    name = f"eval_{args.eval_backend}.json" if args.restore else "result.json"
    with open(os.path.join(args.out, name), "w") as f:
        json.dump(result, f, indent=1, default=str)
    if not args.restore:
        print(f"brax_ppo: {latest['steps']:,} env steps in {train_s:.1f} s; 90% noise-free success "
              f"at {solved or 'never'}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
