"""Evaluate trained policies (or the scripted expert) the way the paper tests them.

Table 4 (Sec 4.4): 500 deterministic assembly trials per task: time per assembly in simulated
seconds over the successful trials, its standard deviation and the success rate, plus the collision
rate and why the other trials failed. Table 6 (Sec 5.3): the four generalization experiments
(1 fixed pose; 2 position varied; 3 hole tilted 45°; 4 both), a column group per policy;
--experiment 5 is the hole anywhere (not in the paper: position, height, a tilt towards any side
and a yaw drawn per trial).

Examples:
    python eval.py --checkpoint runs/dmddpg_square                       # Table 4, run's own task
    python eval.py --checkpoint runs/ddpg runs/maddpg runs/dmddpg --experiment all   # Table 6
    python eval.py --policy expert --task both --trials 8 --backend kinematic
    python eval.py --checkpoint runs/dmddpg_square --trials 100 --video rollout.gif
    python eval.py --checkpoint checkpoints/dmddpg_square_rl_cpu_anywhere --experiment 5 --trials 64
    python eval.py --policy expert search --pose-error-mm 1 --trials 8     # hole 1 mm off
    python eval.py --checkpoint runs/dmddpg_square --policy checkpoint expert search --robustness
    python eval.py --policy search --env admittance=true --search follow_wall=0.2 \
        --search slow_bore_depth=0.002 --pose-error-deg 1 --trials 4 --max-steps 2500   # a tilted bore

--pose-error-mm X / --pose-error-deg Y move the physical hole off the pose the policies are told by
exactly X mm sideways and Y degrees of axis tilt, in a direction drawn per trial. --robustness runs
the grid of such errors (lateral 0, 0.25, 0.5, 1, 2 mm; angular 0, 0.5, 1, 2 deg) for every policy
and writes the robustness table instead of Table 4. --search FIELD=VALUE sets the search's
``SearchConfig`` (mjx_assembly/env/search.py), recorded in eval.json.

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

from mjx_assembly.cli_fields import OneLineParser, parse_assignments
from mjx_assembly.env.assembly import make_env
from mjx_assembly.configs import ConfigError
from mjx_assembly.env.config import EXPERIMENTS, PAPER_EXPERIMENTS, EnvConfig
from mjx_assembly.env.search import SearchConfig, make_search
from mjx_assembly.eval.config import EvalConfig, EvalError, eval_env_config
from mjx_assembly.eval import robustness
from mjx_assembly.eval.policies import expert_policy, load_run, search_policy
from mjx_assembly.eval.rollout import compile_rollout, evaluate_policy
from mjx_assembly.eval.statistics import summarize
from mjx_assembly.eval.tables import report_text
from mjx_assembly.eval.writers import (check_out_dir, config_dict, default_out_dir, trial_rows,
                                       write_outputs)
from mjx_assembly.names import display_name
from mjx_assembly.viz import video

EXPERIMENT_CHOICES = tuple(map(str, EXPERIMENTS)) + ("all",)


def build_parser() -> OneLineParser:
    p = OneLineParser(prog="eval.py", description=__doc__,
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", nargs="+", default=[], metavar="RUN_DIR",
                   help="train.py run directories (config.json + checkpoints/); one column group each")
    p.add_argument("--policy", nargs="+", choices=("checkpoint", "expert", "search"), default=None,
                   help="what to evaluate: the checkpoints' actors, the scripted expert, the expert "
                        "with a force-guided search at the hole, or several (default: checkpoint "
                        "with --checkpoint, else expert)")
    p.add_argument("--step", type=int, default=None, help="checkpoint step to load (default: latest)")
    p.add_argument("--trials", type=int, default=500, help="trials per policy, task and experiment "
                   "(Sec 4.4: 500; Sec 5.3: 100)")
    p.add_argument("--task", choices=("square", "round", "both"), default=None,
                   help="hole(s) to test on (default: each run's own task; square for the expert)")
    p.add_argument("--experiment", choices=EXPERIMENT_CHOICES, default=None,
                   help="Sec 5.3 experiment(s), 5 the hole anywhere, all the paper's four; given, the "
                        "Table 6 layout is printed too (default: 1)")
    p.add_argument("--backend", choices=("mjx", "kinematic"), default=None,
                   help="env physics (default: the run's; mjx for the expert)")
    p.add_argument("--max-steps", type=int, default=None,
                   help="step limit per trial (default: the run's max_episode_steps)")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed of the trials' hole poses")
    p.add_argument("--seed-index", type=int, default=None,
                   help="with a --num-seeds run, evaluate only this seed (default: all, pooled)")
    p.add_argument("--batch-trials", type=int, default=None, help="trials per device batch (memory)")
    p.add_argument("--chunk-steps", type=int, default=25, help="env steps per jitted scan")
    p.add_argument("--pose-error-mm", type=float, default=0.0, metavar="X",
                   help="physical hole X mm off the observed pose, sideways, direction drawn per trial")
    p.add_argument("--pose-error-deg", type=float, default=0.0, metavar="Y",
                   help="physical hole axis tilted Y degrees off the observed one, about an axis "
                        "drawn per trial")
    p.add_argument("--robustness", nargs="?", const="cross", choices=("cross", "full"), default=None,
                   help="run the grid of pose errors for every policy: each lateral size with 0 deg "
                        "and each angular size with 0 mm (cross, the default), or every combination "
                        "(full); --trials per cell")
    p.add_argument("--robustness-mm", default=None, metavar="LIST",
                   help="lateral sizes of the grid, mm, comma-separated (default 0,0.25,0.5,1,2)")
    p.add_argument("--robustness-deg", default=None, metavar="LIST",
                   help="angular sizes of the grid, degrees, comma-separated (default 0,0.5,1,2)")
    p.add_argument("--env", action="append", default=[], metavar="FIELD=VALUE",
                   help="set an EnvConfig field for every policy after the test conditions, e.g. "
                        "--env admittance=true --env hole_chamfer=0.001 (repeatable; JSON values)")
    p.add_argument("--search", action="append", default=[], metavar="FIELD=VALUE",
                   help="set a SearchConfig field of --policy search (mjx_assembly/env/search.py), "
                        "e.g. --search follow_wall=0.2 (repeatable; JSON values)")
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
    for name in ("pose_error_mm", "pose_error_deg"):
        if not 0.0 <= getattr(args, name) < float("inf"):
            parser.error(f"--{name.replace('_', '-')} must be a finite number >= 0, got {getattr(args, name)}")
    args.env = parse_assignments(parser, args.env, "--env")
    if args.search and "search" not in args.policy:
        parser.error("--search sets the force-guided search: it needs --policy search")
    try:
        args.search = SearchConfig(**dict(parse_assignments(parser, args.search, "--search")))
    except (TypeError, ConfigError) as e:
        parser.error(f"--search: {e}")
    if args.robustness is None:
        for name in ("robustness_mm", "robustness_deg"):
            if getattr(args, name) is not None:
                parser.error(f"--{name.replace('_', '-')} needs --robustness")
        return
    if args.pose_error_mm or args.pose_error_deg:
        parser.error("--robustness runs its own pose errors; leave out --pose-error-mm/--pose-error-deg")
    if args.video:
        parser.error("--video shows one condition: use it with --pose-error-mm/--pose-error-deg, "
                     "not --robustness")
    if args.experiment == "all":
        parser.error("--robustness runs one experiment at a time (--experiment 1, 2, 3, 4 or 5)")
    for name, default in (("robustness_mm", robustness.LATERAL_MM), ("robustness_deg", robustness.ANGULAR_DEG)):
        text = getattr(args, name)
        try:
            sizes = default if text is None else tuple(float(x) for x in text.split(","))
        except ValueError:
            parser.error(f"--{name.replace('_', '-')} needs comma-separated numbers, got {text!r}")
        if any(not 0.0 <= x < float("inf") for x in sizes):
            parser.error(f"--{name.replace('_', '-')} sizes must be finite and >= 0, got {text!r}")
        setattr(args, name, sizes)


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

    experiments = list(PAPER_EXPERIMENTS) if args.experiment == "all" else [int(args.experiment or 1)]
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
    if args.robustness:
        cells = robustness.grid_cells(args.robustness_mm, args.robustness_deg,
                                      full=args.robustness == "full")

    for job in jobs:
        for task in job["tasks"]:
            # One env and one compiled rollout per policy serve every experiment of this task: the
            # experiments differ only in the hole poses drawn (eval.rollout.reset_inputs), and every
            # cell of a robustness grid: its pose error sizes are inputs of the rollout.
            rollout_env, compiled = None, {}
            for e in experiments:
                try:
                    env_cfg = eval_env_config(job["base"], e, task=task,
                                                 paper_conditions=eval_config.paper_conditions)
                    env_cfg = env_cfg.replace(**dict(args.env))
                    if args.robustness:
                        run_cfg = robustness.grid_env_config(env_cfg, cells)
                    else:
                        env_cfg = run_cfg = _with_pose_error(env_cfg, args)
                    env = make_env(run_cfg)
                    if job["kind"] == "search":
                        make_search(env, job["search_config"])  # its settings against the env's
                except (ConfigError, TypeError) as err:
                    sys.stderr.write(f"eval.py: error: {job['label']}: {err}\n")
                    return 2
                if rollout_env is None:
                    rollout_env = env
                t0 = time.time()
                label = f"eval.py: {job['label']} on {task}, experiment {e}"
                base = {"label": job["label"], "policy": job["kind"], "run": job["run_dir"],
                        "checkpoint_step": job["step"], "task": task, "experiment": e,
                        "train_config": job["train_config"], "seeds": job["seeds"]}
                if job["kind"] == "search":
                    base["search_config"] = dataclasses.asdict(job["search_config"])
                if args.robustness:
                    sizes, cell = robustness.trial_sizes(cells, eval_config.trials)
                    grid = dataclasses.replace(eval_config, trials=len(sizes))
                    records, policy = _evaluate(job, rollout_env, env, grid, compiled,
                                                progress=f"{label}, {len(cells)} pose errors",
                                                pose_error=sizes if run_cfg.pose_uncertain else None)
                    cell = np.tile(cell, len(records["success"]) // len(cell))  # seeds pooled
                    per_cell = robustness.split_records(records, cell, len(cells))
                    for (mm, deg), rec in zip(cells, per_cell):
                        cell_cfg = robustness.with_pose_error(env_cfg, mm, deg)
                        result = {**base, "pose_error_mm": mm, "pose_error_deg": deg,
                                  "summary": summarize(rec, env_cfg.control_dt),
                                  "env_config": config_dict(cell_cfg)}
                        results.append(result)
                        trial_table += trial_rows(result, rec, env_cfg.control_dt)
                    print(f"{label}: {len(cells)} pose errors x {eval_config.trials} trials, "
                          f"{int(records['success'].sum())}/{len(records['success'])} succeeded "
                          f"({time.time() - t0:.1f} s)", flush=True)
                    continue
                records, policy = _evaluate(job, rollout_env, env, eval_config, compiled,
                                            progress=label)
                summary = summarize(records, env_cfg.control_dt)
                result = {**base, "summary": summary, "env_config": config_dict(env_cfg),
                          "wall_time_s": round(time.time() - t0, 2)}
                if args.pose_error_mm or args.pose_error_deg:
                    result.update(pose_error_mm=args.pose_error_mm, pose_error_deg=args.pose_error_deg)
                results.append(result)
                trial_table += trial_rows(result, records, env_cfg.control_dt)
                print(f"{label}: {summary['successes']}/{summary['trials']} succeeded "
                      f"({time.time() - t0:.1f} s)", flush=True)
                if video_job is None:  # the video rolls out its own env of this experiment
                    video_job = (env, policy, job["label"], task, e)

    meta = {"command": "python eval.py " + " ".join(argv if argv is not None else sys.argv[1:]),
            "eval_config": dataclasses.asdict(eval_config), "experiments": experiments,
            "wall_time_s": round(time.time() - t_start, 2)}
    if args.robustness:
        meta["robustness_cells"] = cells
        paths = write_outputs(out_dir, results, trial_table, meta, experiments,
                              markdown=robustness.report_markdown(results))
        print()
        print(robustness.report_text(results))
        print(f"\neval.py: wrote {paths['eval.json']}, {paths['eval.md']}, {paths['trials.csv']}")
        return 0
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
        base = run.train_config.env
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
    for kind in ("expert", "search"):
        if kind not in args.policy:
            continue
        if loaded:  # test the scripted policies on the same env settings as the first run
            base = jobs[0]["base"]
            tasks = _tasks(args.task, base.task)
            if args.task is None:
                tasks = list(dict.fromkeys(t for j in jobs for t in j["tasks"]))
        else:
            base = EnvConfig(backend=args.backend or "mjx")
            if args.max_steps:
                base = base.replace(max_episode_steps=args.max_steps)
            tasks = _tasks(args.task, "square")
        jobs.append({"kind": kind, "label": display_name(kind), "run": None,
                     "run_dir": None, "step": None, "base": base, "tasks": tasks, "seeds": [0],
                     "train_config": None,
                     "search_config": args.search if kind == "search" else None})
    return jobs


def _with_pose_error(env_cfg, args):
    """The env config of a plain evaluation at --pose-error-mm / --pose-error-deg (if given)."""
    if not (args.pose_error_mm or args.pose_error_deg):
        return env_cfg
    return robustness.with_pose_error(env_cfg, args.pose_error_mm, args.pose_error_deg)


def _tasks(requested: str | None, own: str) -> list[str]:
    if requested is None:
        return [own]
    return ["round", "square"] if requested == "both" else [requested]


def _evaluate(job: dict, env, hole_env, eval_config, compiled: dict, progress: str | None = None,
              pose_error=None):
    """Records of one job: a scripted policy (expert, search), or each seed of a run (pooled,
    seed-tagged), rolled out on ``env`` with hole poses from ``hole_env``'s experiment.
    ``compiled`` caches the compiled rollout on ``env`` for the next experiment and, since an
    actor's parameters are an argument of it, for the run's next seed. ``progress``: the label of
    a compile line and progress bar. ``pose_error``: per-trial pose error sizes (a robustness
    grid)."""
    scripted = {"expert": expert_policy,
                "search": lambda env: search_policy(env, job["search_config"])}

    def run(seed):
        policy = scripted[job["kind"]](env) if seed is None else job["run"].policy(seed)
        kind = "scripted" if seed is None else "actor"
        if kind not in compiled:
            compiled[kind] = compile_rollout(env, policy, eval_config)
        rollout = compiled[kind]
        label = progress if seed is None or len(job["seeds"]) == 1 else f"{progress}, seed {seed}"
        return evaluate_policy(env, policy, eval_config, hole_env=hole_env, compiled=rollout,
                                  progress=label, pose_error=pose_error), policy

    if job["kind"] in scripted:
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
