"""Evaluate trained policies (or the scripted expert) the way the paper tests them.

Table 4 (Sec 4.4): 500 deterministic assembly trials per task: time per assembly in simulated
seconds over the successful trials, its standard deviation and the success rate, plus the collision
rate and why the other trials failed. Table 6 (Sec 5.3): the four generalization experiments
(1 fixed pose; 2 position varied; 3 hole tilted 45°; 4 both), a column group per policy.

Examples:
    python eval.py --checkpoint runs/dmddpg_square                       # Table 4, run's own task
    python eval.py --checkpoint runs/ddpg runs/maddpg runs/dmddpg --experiment all   # Table 6
    python eval.py --policy expert --task both --trials 8 --backend kinematic
    python eval.py --checkpoint runs/dmddpg_square --trials 100 --video rollout.gif

Writes OUT/eval.json (every figure, with the env config and checkpoint it came from), OUT/eval.md
(the tables in markdown) and OUT/trials.csv (one row per trial). OUT defaults to a new folder
runs/eval/<checkpoint>_<date-time>; an OUT that already holds an evaluation is refused unless
--overwrite is given.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import numpy as np

from mjx_assembly.cli_fields import OneLineParser
from mjx_assembly.env.assembly import make_env
from mjx_assembly.env.config import ConfigError, EnvConfig
from mjx_assembly.eval.config import EvalConfig, EvalError, eval_env_config
from mjx_assembly.eval.policies import expert_policy, load_run
from mjx_assembly.eval.rollout import compile_rollout, evaluate_policy
from mjx_assembly.eval.statistics import summarize
from mjx_assembly.eval.tables import report_text
from mjx_assembly.eval.writers import (check_out_dir, config_dict, default_out_dir, trial_rows,
                                       write_outputs)
from mjx_assembly.names import display_name
from mjx_assembly.viz import video

EXPERIMENT_CHOICES = ("1", "2", "3", "4", "all")


def build_parser() -> OneLineParser:
    p = OneLineParser(prog="eval.py", description=__doc__,
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", nargs="+", default=[], metavar="RUN_DIR",
                   help="train.py run directories (config.json + checkpoints/); one column group each")
    p.add_argument("--policy", nargs="+", choices=("checkpoint", "expert"), default=None,
                   help="what to evaluate: the checkpoints' actors, the scripted expert, or both "
                        "(default: checkpoint with --checkpoint, else expert)")
    p.add_argument("--step", type=int, default=None, help="checkpoint step to load (default: latest)")
    p.add_argument("--trials", type=int, default=500, help="trials per policy, task and experiment "
                   "(Sec 4.4: 500; Sec 5.3: 100)")
    p.add_argument("--task", choices=("square", "round", "both"), default=None,
                   help="hole(s) to test on (default: each run's own task; square for the expert)")
    p.add_argument("--experiment", choices=EXPERIMENT_CHOICES, default=None,
                   help="Sec 5.3 experiment(s); given, the Table 6 layout is printed too (default: 1)")
    p.add_argument("--backend", choices=("mjx", "kinematic"), default=None,
                   help="env physics (default: the run's; mjx for the expert)")
    p.add_argument("--max-steps", type=int, default=None,
                   help="step limit per trial (default: the run's max_episode_steps)")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed of the trials' hole poses")
    p.add_argument("--seed-index", type=int, default=None,
                   help="with a --num-seeds run, evaluate only this seed (default: all, pooled)")
    p.add_argument("--batch-trials", type=int, default=None, help="trials per device batch (memory)")
    p.add_argument("--chunk-steps", type=int, default=25, help="env steps per jitted scan")
    p.add_argument("--train-conditions", action="store_true",
                   help="keep the run's start pose noise and tilt/yaw randomization instead of the "
                        "paper's test conditions")
    p.add_argument("--out", default=None, help="output directory (default: a new folder "
                   "runs/eval/<checkpoint name(s) or expert>_<date-time>)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the evaluation already in --out (refused without this flag)")
    p.add_argument("--video", default=None, metavar="FILE.gif|FILE.mp4",
                   help="also render rollouts of the first policy, task and experiment")
    p.add_argument("--video-trials", type=int, default=2, help="rollouts in the video")
    p.add_argument("--camera", default="closeup", help="scene camera for the video (closeup, overview)")
    p.add_argument("--fps", type=int, default=10, help="video frames per second (10 = real time)")
    return p


def _check_args(parser: OneLineParser, args) -> None:
    if args.policy is None:
        args.policy = ["checkpoint"] if args.checkpoint else ["expert"]
    if "checkpoint" in args.policy and not args.checkpoint:
        parser.error("--policy checkpoint needs --checkpoint RUN_DIR [RUN_DIR ...]")
    if args.checkpoint and "checkpoint" not in args.policy:
        parser.error("--checkpoint given but --policy does not include 'checkpoint'")
    for name in ("trials", "video_trials", "chunk_steps", "fps"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    for name in ("max_steps", "batch_trials"):
        value = getattr(args, name)
        if value is not None and value < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1, got {value}")
    if args.video is not None and os.path.splitext(args.video)[1].lower() not in (".gif", ".mp4"):
        parser.error(f"--video must end in .gif or .mp4, got {args.video!r}")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _check_args(parser, args)

    # Before any renderer exists: a backend that cannot render fails here, not after the evaluation.
    if args.video:
        try:
            video.select_gl_backend()
        except video.RenderError as e:
            sys.stderr.write(f"eval.py: error: {e}\n")
            return 2

    # Checked before anything is loaded or compiled; never into an earlier evaluation.
    out_dir = args.out or default_out_dir(args.checkpoint, with_expert="expert" in args.policy)
    problem = check_out_dir(out_dir, overwrite=args.overwrite)
    if problem:
        parser.error(f"--out {problem}")

    experiments = [1, 2, 3, 4] if args.experiment == "all" else [int(args.experiment or 1)]
    try:
        eval_config = EvalConfig(trials=args.trials, max_steps=args.max_steps, seed=args.seed,
                                    chunk_steps=args.chunk_steps, batch_trials=args.batch_trials,
                                    paper_conditions=not args.train_conditions)
        jobs = _plan(args)
    except EvalError as e:
        sys.stderr.write(f"eval.py: error: {e}\n")
        return 2
    except ConfigError as e:
        sys.stderr.write(f"eval.py: error: {e}\n")
        return 2

    results, trial_table, video_job = [], [], None
    t_start = time.time()
    for job in jobs:
        for task in job["tasks"]:
            # One env and one compiled rollout per policy serve every experiment of this task: the
            # experiments differ only in the hole poses drawn (eval.rollout.reset_inputs).
            rollout_env, compiled = None, {}
            for e in experiments:
                try:
                    env_cfg = eval_env_config(job["base"], e, task=task,
                                                 paper_conditions=eval_config.paper_conditions)
                    env = make_env(env_cfg.task, config=env_cfg)
                except ConfigError as err:
                    sys.stderr.write(f"eval.py: error: {job['label']}: {err}\n")
                    return 2
                if rollout_env is None:
                    rollout_env = env
                t0 = time.time()
                records, policy = _evaluate(job, rollout_env, env, eval_config, compiled,
                                            progress=f"eval.py: {job['label']} on {task}, experiment {e}")
                summary = summarize(records, env_cfg.control_dt)
                result = {"label": job["label"], "policy": job["kind"], "run": job["run_dir"],
                          "checkpoint_step": job["step"], "task": task, "experiment": e,
                          "summary": summary, "env_config": config_dict(env_cfg),
                          "train_config": job["train_config"], "seeds": job["seeds"],
                          "wall_time_s": round(time.time() - t0, 2)}
                results.append(result)
                trial_table += trial_rows(result, records, env_cfg.control_dt)
                print(f"eval.py: {job['label']} on {task}, experiment {e}: "
                      f"{summary['successes']}/{summary['trials']} succeeded "
                      f"({time.time() - t0:.1f} s)", flush=True)
                if video_job is None:  # the video rolls out its own env of this experiment
                    video_job = (env, policy, job["label"], task, e)

    meta = {"command": "python eval.py " + " ".join(argv if argv is not None else sys.argv[1:]),
            "eval_config": dataclasses.asdict(eval_config), "experiments": experiments,
            "wall_time_s": round(time.time() - t_start, 2)}
    table6 = args.experiment is not None  # the Table 6 layout is asked for with --experiment
    paths = write_outputs(out_dir, results, trial_table, meta, experiments, with_table6=table6)
    print()
    print(report_text(results, experiments, with_table6=table6))
    print(f"\neval.py: wrote {paths['eval.json']}, {paths['eval.md']}, {paths['trials.csv']}")

    if args.video:
        env, policy, label, task, e = video_job
        try:
            path = video.render_rollouts(env, policy, args.video, trials=args.video_trials,
                                             seed=args.seed, max_steps=eval_config.max_steps,
                                             camera=args.camera, fps=args.fps,
                                             title=f"{label} | {task} | experiment {e}",
                                             progress=f"eval.py: video of {label}")
        except video.RenderError as err:
            sys.stderr.write(f"eval.py: error: {err}\n")
            return 2
        print(f"eval.py: wrote {path}")
    return 0


def _plan(args) -> list[dict]:
    """What to evaluate: one job per checkpoint (and one for the expert), with its base env config."""
    jobs = []
    loaded = []
    if "checkpoint" in args.policy:
        for run_dir in args.checkpoint:
            run = load_run(run_dir, step=args.step,
                              warn=lambda text: sys.stderr.write(f"eval.py: warning: {text}\n"))
            if args.seed_index is not None and not 0 <= args.seed_index < run.num_seeds:
                raise EvalError(f"checkpoint {run_dir!r}: --seed-index {args.seed_index} out of "
                                   f"range (run has {run.num_seeds} seed(s))")
            loaded.append(run)
    # Two runs of one algorithm (e.g. a baseline and a variant) need distinct labels.
    labels = [r.label for r in loaded]
    for run in loaded:
        label = run.label
        if labels.count(label) > 1:
            label = f"{label} ({os.path.basename(os.path.normpath(run.run_dir))})"
        base = run.train_config.env_config()
        if args.backend:
            base = base.replace(backend=args.backend)
        if args.max_steps:
            base = base.replace(max_episode_steps=args.max_steps)
        tasks = _tasks(args.task, base.task)
        if args.task in ("square", "round") and args.task != base.task:
            sys.stderr.write(f"eval.py: warning: {run.run_dir} trained on the {base.task} hole, "
                             f"testing on {args.task}\n")
        seeds = [args.seed_index] if args.seed_index is not None else list(range(run.num_seeds))
        jobs.append({"kind": "checkpoint", "label": label, "run": run, "run_dir": run.run_dir,
                     "step": run.step, "base": base, "tasks": tasks, "seeds": seeds,
                     "train_config": run.train_config.to_dict()})
    if "expert" in args.policy:
        if loaded:  # test the expert on the same env settings as the first run
            base = jobs[0]["base"]
            tasks = _tasks(args.task, base.task)
            if args.task is None:
                tasks = list(dict.fromkeys(t for j in jobs for t in j["tasks"]))
        else:
            base = EnvConfig(backend=args.backend or "mjx")
            if args.max_steps:
                base = base.replace(max_episode_steps=args.max_steps)
            tasks = _tasks(args.task, "square")
        jobs.append({"kind": "expert", "label": display_name("expert"), "run": None,
                     "run_dir": None, "step": None, "base": base, "tasks": tasks, "seeds": [0],
                     "train_config": None})
    return jobs


def _tasks(requested: str | None, own: str) -> list[str]:
    if requested is None:
        return [own]
    return ["round", "square"] if requested == "both" else [requested]


def _evaluate(job: dict, env, hole_env, eval_config, compiled: dict, progress: str | None = None):
    """Records of one job: the expert, or each seed of a run (pooled, seed-tagged), rolled out on
    ``env`` with hole poses from ``hole_env``'s experiment. ``compiled`` caches, per seed, the
    policy and its compiled rollout on ``env`` for the next experiment. ``progress``: the label of
    a compile line and progress bar."""
    def run(seed):
        if seed not in compiled:
            policy = expert_policy(env) if seed is None else job["run"].policy(seed)
            compiled[seed] = policy, compile_rollout(env, policy, eval_config)
        policy, rollout = compiled[seed]
        label = progress if seed is None or len(job["seeds"]) == 1 else f"{progress}, seed {seed}"
        return evaluate_policy(env, policy, eval_config, hole_env=hole_env, compiled=rollout,
                                  progress=label), policy

    if job["kind"] == "expert":
        return run(None)
    parts, first = [], None
    for s in job["seeds"]:
        records, policy = run(s)
        first = first or policy
        records["seed"] = np.full(records["success"].shape, s)
        parts.append(records)
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}, first


if __name__ == "__main__":
    sys.exit(main())
