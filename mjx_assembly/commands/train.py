"""Train DMDDPG, MADDPG or DDPG on the shaft-hole assembly task.

    python train.py                                   # GPU: DMDDPG, square hole, reward only on
                                                      # MJX (gpu_rl, first-run budget), 4-6 min
                                                      # no GPU: the guided cpu_guided preset, 1-3 min
    python train.py --preset paper                    # the paper's Table 3 settings
    python train.py --algo maddpg --task round --num-seeds 3 --out runs/maddpg_round
    python train.py --out runs/maddpg_round --resume  # continue a stopped run exactly

Writes RUN_DIR/config.json, RUN_DIR/metrics.jsonl (one row per chunk), RUN_DIR/checkpoints/ and,
if tensorboardX is installed, RUN_DIR/tensorboard/.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from typing import Any

import jax

from mjx_assembly.agents.config import AgentConfig
from mjx_assembly.cli_fields import FieldFlag, OneLineParser, field_flags, parse_assignments
from mjx_assembly.console import Ticker
from mjx_assembly.env.assembly import make_env
from mjx_assembly.configs import ConfigError
from mjx_assembly.env.config import EXPERIMENTS, EnvConfig, experiment_settings
from mjx_assembly.train.checkpoint import CheckpointError, Checkpointer, save_actor
from mjx_assembly.train.config import (DEFAULT_CPU_PRESET, DEFAULT_GPU_PRESET, PRESETS,
                                       TrainConfig, preset)
from mjx_assembly.train.distributed import (DistributedError, check_devices, describe, make_mesh,
                                            make_sharded_train, maybe_initialize_distributed)
from mjx_assembly.train.first_run import default_run, outcome_line, startup_line
from mjx_assembly.train.logs import MetricsWriter, Progress, read_metrics, summary
from mjx_assembly.train.rundir import (ONLINE_SNAPSHOT_DIR, SNAPSHOT_DIR, RunDirError, TermSignal, claim,
                                       read_stored_config, write_json)
from mjx_assembly.train.trainer import chunk_row, nonfinite_report, seed_key

# The env fields that keep flags of their own (every other one is --env FIELD=VALUE).
ENV_FLAG_FIELDS = ("task", "backend", "max_episode_steps", "gamma")
_FLAGGED = ({f.name for f in dataclasses.fields(TrainConfig)}
            | {f.name for f in dataclasses.fields(AgentConfig)} | set(ENV_FLAG_FIELDS))
# Flag name → FieldFlag, generated from the config fields and the docstring under each. Defaults
# come from the preset, so every flag defaults to "not given" and only given flags change it.
CONFIG_FLAGS: dict[str, FieldFlag] = {f.flag: f for f in (
    field_flags(AgentConfig, only=("algo",), flagged=_FLAGGED)
    + field_flags(EnvConfig, only=ENV_FLAG_FIELDS, flagged=_FLAGGED)
    + field_flags(TrainConfig, exclude=("env", "agent"), flagged=_FLAGGED)
    + field_flags(AgentConfig, exclude=("algo",), flagged=_FLAGGED))}
# Settings that may change when resuming (they do not change what one chunk computes).
RESUMABLE = {"total_episodes", "checkpoint_every", "keep_checkpoints", "snapshot_every"}


def _bool(text: str) -> bool:
    if text.lower() in ("1", "true", "yes", "on"):
        return True
    if text.lower() in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected 0 or 1, got {text!r}")


def build_parser() -> OneLineParser:
    p = OneLineParser(prog="train.py", description=__doc__,
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--preset", choices=tuple(PRESETS), default=None,
                   help=" ".join(f"{k}: {v.doc}" for k, v in PRESETS.items())
                   + f" Default: {DEFAULT_GPU_PRESET} with a GPU, {DEFAULT_CPU_PRESET} without one, each "
                   "with a first-run budget (the start-up line prints it).")
    group = p.add_argument_group("training settings (each defaults to the preset's value)")
    for flag, f in CONFIG_FLAGS.items():
        group.add_argument(flag, dest=f.field, type=_bool if f.type is bool else f.type, default=None,
                           choices=f.choices, help=f.help)
        if f.field == "backend":  # beside the task's other flags
            group.add_argument("--experiment", type=int, choices=EXPERIMENTS, default=None,
                               help="hole-pose randomization of Sec 5.3: 1 fixed, 2 position varied, "
                                    "3 tilted 45°, 4 both; or 5, the hole anywhere (not in the paper: "
                                    "position, height, tilt towards any side and yaw drawn per "
                                    "episode); sets the env's hole-pose fields over the preset's, and "
                                    "--env may set them again")
    p.add_argument("--env", action="append", default=[], metavar="FIELD=VALUE",
                   help="set any EnvConfig field, e.g. --env shaping_potential=1.0 "
                        "--env start_noise=0.05 (repeatable; values parsed as JSON, else text)")
    p.add_argument("--out", default=None,
                   help="run directory (default: runs/<algo>_<task>_seed<seed>_<date-time>)")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --out from its latest checkpoint, with its stored config")
    p.add_argument("--overwrite", action="store_true",
                   help="start a fresh run in an --out that holds one, deleting its config, metrics "
                        "and checkpoints")
    p.add_argument("--max-chunks", type=int, default=None,
                   help="stop after this many chunks in total (resumable sessions; tests)")
    p.add_argument("--max-seconds", type=float, default=None,
                   help="stop after the chunk that passes this many seconds of training in this "
                        "invocation (compile not counted) and save a checkpoint: fits a run into a "
                        "time-limited session, to be continued with --resume")
    p.add_argument("--no-tensorboard", action="store_true", help="do not write TensorBoard events")
    p.add_argument("--devices", type=int, default=None, metavar="N",
                   help="data-parallel over the first N devices: envs, replay and each update's batch "
                        "split over them, parameters replicated (default: all devices; num-envs and "
                        "batch-size must divide by N). A resumed run may use another N.")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def given_settings(parser: OneLineParser, args: argparse.Namespace
                   ) -> tuple[dict[str, Any], dict[str, str]]:
    """The settings the command line gives, by name, and the flag that gave each. A setting named
    twice (``--task square --env task=round``, or one ``--env`` field twice) is refused: a command
    line gives each setting one value. ``--experiment`` is a bundle of hole-pose settings, like a
    preset's, that ``--env`` may refine (``--experiment 4 --env hole_tilt=0.35``)."""
    settings: dict[str, Any] = {}
    sources: dict[str, str] = {}
    if args.experiment is not None:
        for name, value in experiment_settings(args.experiment).items():
            settings[name], sources[name] = value, "--experiment"
    bundled = set(settings)

    def put(name: str, value: Any, source: str) -> None:
        if name in sources and name not in bundled:
            parser.error(f"{source} and {sources[name]} both set {name} ({value!r} and "
                         f"{settings[name]!r}): give it once")
        bundled.discard(name)
        settings[name], sources[name] = value, source

    for flag, f in CONFIG_FLAGS.items():
        if getattr(args, f.field) is not None:
            put(f.field, getattr(args, f.field), flag)
    env_fields = {f.name for f in dataclasses.fields(EnvConfig)}
    for name, value in parse_assignments(parser, args.env, "--env"):
        if name not in env_fields:
            parser.error(f"--env: {name!r} is not an EnvConfig field")
        put(name, value, "--env")
    return settings, sources


def _name_flag(message: str, sources: dict[str, str]) -> str:
    """Point a config error at the flag that set the setting it names."""
    flag = next((source for name, source in sources.items() if message.startswith(name + " ")), None)
    return f"{flag}: {message}" if flag else message


def _has_gpu() -> bool:
    return jax.default_backend() in ("gpu", "cuda", "rocm")


def _compile_hint(config: TrainConfig) -> str:
    """How long the chunk's compile takes here, from what was measured (RESULTS.md)."""
    if not _has_gpu():
        return "10-60 s on a CPU"
    if config.env.backend == "mjx":
        return "about 2 min for MJX on one H100 or H200, less from JAX's compilation cache"
    return "15-25 s for the kinematic toy on one H100"


def resolve(argv: list[str] | None = None):
    """Parse and validate everything (no compilation): (args, config, preset name, run dir)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    given, sources = given_settings(parser, args)
    if args.max_chunks is not None and args.max_chunks < 1:
        parser.error(f"--max-chunks must be >= 1, got {args.max_chunks}")
    if args.max_seconds is not None and not args.max_seconds > 0:
        parser.error(f"--max-seconds must be > 0, got {args.max_seconds}")

    if args.resume:
        if args.out is None:
            parser.error("--resume needs --out RUN_DIR")
        if args.overwrite:
            parser.error("--resume continues the run in --out; --overwrite would delete it")
        try:
            stored = read_stored_config(args.out)
        except RunDirError as e:
            parser.error(str(e))
        fixed = sorted({sources[name] for name in set(given) - RESUMABLE})
        if fixed:
            parser.error("--resume continues the stored config; these flags cannot change: "
                         + ", ".join(fixed))
        try:
            config = TrainConfig.from_dict(stored["config"])
        except (ConfigError, TypeError, ValueError, AttributeError) as e:
            parser.error(f"--resume: {os.path.join(args.out, 'config.json')} does not hold a valid "
                         f"config ({' '.join(str(e).split())})")
        try:
            config = config.replace(**given)
        except (ConfigError, TypeError) as e:
            parser.error(_name_flag(str(e), sources))
        return args, config, stored.get("preset", "?"), args.out

    # Validate before any device probing: against the named preset, whose own settings a flag may
    # need (--preset cpu_rl --env obs_shared_relative_pose=true), else against the paper's.
    try:
        preset(args.preset or "paper", **given)
    except (ConfigError, TypeError) as e:  # TypeError: a value of the wrong type reached a check
        parser.error(_name_flag(str(e), sources))
    name = args.preset
    if name is None:
        gpu = _has_gpu()
        name, overrides, _ = default_run(gpu)
        given = {**overrides, **given}
    try:
        config = preset(name, **given)
    except (ConfigError, TypeError) as e:
        parser.error(_name_flag(str(e), sources))
    if args.preset is None:
        print(startup_line(argv if argv is not None else sys.argv[1:], gpu), flush=True)
    out = args.out or os.path.join(
        "runs", f"{config.agent.algo}_{config.env.task}_seed{config.seed}_{time.strftime('%Y%m%d-%H%M%S')}")
    return args, config, name, out


# --- devices (train.distributed) ----------------------------------------------------------------

def _check_devices(args, config) -> int:
    """The device count of --devices (default all), or a one-line error and exit 2 (no compiling)."""
    if config.snapshot_every and jax.process_count() > 1:
        build_parser().error("--snapshot-every: snapshots are written by a single-process run only "
                             f"(this job has {jax.process_count()} processes)")
    try:
        return check_devices(args.devices, config.num_envs, config.batch_size)
    except DistributedError as e:
        build_parser().error(str(e))


def _claim_run_dir(args, out: str):
    """Lock ``out`` for this run (refusing a second writer or a fresh run over another run), or a
    one-line error and exit 2. Only the first process of a multi-host job writes the directory."""
    if jax.process_index() > 0:
        return None
    try:
        return claim(out, resume=args.resume, overwrite=args.overwrite)
    except RunDirError as e:
        build_parser().error(str(e))


def _restore_intact(ckpt, abstract_state, out: str):
    """The newest checkpoint of ``out`` that passes its checks, one warning line per newer one that
    does not (set aside in ``out/checkpoints.damaged``), or a one-line error and exit 2."""

    def warn(text: str) -> None:
        sys.stderr.write(f"train.py: warning: {text}\n")

    try:
        return ckpt.restore_latest_intact(abstract_state, warn,
                                          set_aside=os.path.join(out, "checkpoints.damaged"))
    except CheckpointError as e:
        build_parser().error(f"--resume {out}: {e}; start it over with --overwrite")


class Snapshots:
    """The evaluated actor alone every ``config.snapshot_every`` chunks, every one kept, in
    ``out/snapshots``: a run directory of its own (the run's config.json, marked as an export of
    that actor, and ``checkpoints/<chunk>``) that eval.py and benchmarks/checkpoint_sweep.py read.
    A run evaluated by its slow actor average also keeps the online actor, the one its noise-free
    envs act with, in ``out/snapshots_online``: in a run whose actor swings the two part ways
    (benchmarks/RESULTS.md, session 40)."""

    def __init__(self, out: str, config: TrainConfig, config_json: dict):
        self.every = config.snapshot_every
        self.last = None
        kinds = ({SNAPSHOT_DIR: "average", ONLINE_SNAPSHOT_DIR: "online"} if config.actor_average_rate > 0
                 else {SNAPSHOT_DIR: "online"})
        self.directories = {os.path.join(out, name): actor for name, actor in kinds.items()}
        if self.every:
            for directory, actor in self.directories.items():
                os.makedirs(directory, exist_ok=True)
                marker = {"run_dir": os.path.normpath(out), "snapshot_every": self.every, "actor": actor}
                write_json(os.path.join(directory, "config.json"), {**config_json, "exported_from": marker})

    def save(self, chunk: int, state, force: bool = False) -> None:
        if not self.every or chunk == self.last or not (force or chunk % self.every == 0):
            return
        for directory, actor in self.directories.items():
            params = state.actor_average if actor == "average" else state.actor.params
            save_actor(os.path.join(directory, "checkpoints"), chunk, params, keep=None)
        self.last = chunk


def main(argv: list[str] | None = None) -> int:
    maybe_initialize_distributed()  # multi-host job (env vars present) only; before any backend use
    args, config, preset_name, out = resolve(argv)
    num_devices = _check_devices(args, config)
    run_lock = _claim_run_dir(args, out)  # noqa: F841 - held (locked) until the process ends

    os.makedirs(out, exist_ok=True)
    env = make_env(config.env)
    dist = make_sharded_train(config, env, make_mesh(num_devices))  # jitted, with shardings
    init, run_chunk = dist.init, dist.run_chunk
    key = seed_key(config)
    ckpt = Checkpointer(os.path.join(out, "checkpoints"), config.checkpoint_every, config.keep_checkpoints)
    config_json = {"preset": preset_name, "config": config.to_dict()}

    t_compile = time.time()
    if args.resume:
        state, _, meta = _restore_intact(ckpt, dist.abstract_state(key), out)  # onto this mesh
        state = dist.place(state)
        chunk, wall_offset = int(meta["chunk"]), float(meta["wall_time"])
        print(f"train.py: resuming {out} from chunk {chunk}", flush=True)
    else:
        state = init(key)
        chunk, wall_offset = 0, 0.0
    write_json(os.path.join(out, "config.json"), config_json)
    snapshots = Snapshots(out, config, config_json)
    with Ticker(f"train.py: compiling the training chunk (XLA; {_compile_hint(config)})"):
        compiled = run_chunk.lower(state).compile()
    compile_s = time.time() - t_compile
    print(f"train.py: {config.agent.algo} on {config.env.task} ({config.env.backend}), preset {preset_name}, "
          f"{config.num_envs} envs x {config.num_seeds} seed(s); compiled in {compile_s:.1f} s; "
          f"run dir {out}", flush=True)
    print(f"train.py: {describe(dist)}", flush=True)

    writer = MetricsWriter(out, tensorboard=not args.no_tensorboard,
                           resume_from_chunk=chunk if args.resume else None)
    if writer.note:
        print(f"train.py: {writer.note}", flush=True)
    steps_per_chunk = config.steps_per_chunk * config.num_envs * config.num_seeds

    def episodes_done(row) -> int:
        e = row["episodes"]
        return min(e) if isinstance(e, list) else e

    row = None
    done_episodes = int(jax.device_get(state.counters.episodes).min())
    progress = Progress(config.total_episodes, initial=min(done_episodes, config.total_episodes),
                        enabled=not args.no_progress)
    start = time.time()
    term = TermSignal("train.py").install()
    diverged = None
    try:
        # The time budget is checked after a chunk, not before: the chunk that passes it is the
        # last, and a budget shorter than one chunk still runs (and saves) one.
        out_of_time = False
        while (done_episodes < config.total_episodes and not out_of_time and not term.requested
               and (args.max_chunks is None or chunk < args.max_chunks)):
            t0 = time.time()
            last_finite = state, row, chunk  # the chunk's input: no extra device memory held
            state, metrics = compiled(state)
            row = chunk_row(metrics, config.num_envs)  # blocks until the chunk is done
            dt = time.time() - t0
            chunk += 1
            row = {"chunk": chunk, "wall_time": wall_offset + time.time() - start,
                   "env_steps_per_sec": steps_per_chunk / dt, **row}
            writer.write(row)
            progress.update(row)
            done_episodes = episodes_done(row)
            diverged = nonfinite_report(row)
            if diverged:  # keep the last finite state for the final save below
                state, row, chunk = last_finite
                break
            ckpt.save(chunk, state, config_json, {"chunk": chunk, "wall_time": row["wall_time"]})
            snapshots.save(chunk, state)
            out_of_time = args.max_seconds is not None and time.time() - start >= args.max_seconds
    finally:
        progress.close()
        if row is not None:
            ckpt.save(chunk, state, config_json, {"chunk": chunk, "wall_time": row["wall_time"]},
                      force=True)
            snapshots.save(chunk, state, force=True)
        ckpt.close()
        writer.close()
        term.uninstall()  # after the save: a SIGTERM during it must not kill it half-way

    if diverged:
        saved = f"step {chunk}" if chunk > 0 else "none"  # saved above, or the step resumed from
        sys.stderr.write(f"train.py: error: {diverged}: stopped. Last finite checkpoint: {saved} in "
                         f"{out}/checkpoints (--resume would repeat the same computation: start a new "
                         "run with lower learning rates or other settings)\n")
        return 1

    rows = read_metrics(out)
    print(f"train.py: {summary(rows)}", flush=True)
    print(f"train.py: wrote {out}/config.json, {out}/metrics.jsonl, {out}/checkpoints/", flush=True)
    if term.requested:
        print(f"train.py: stopped by SIGTERM after chunk {chunk}; continue with: python train.py "
              f"--out {out} --resume", flush=True)
    expected = None
    if args.preset is None and not args.resume:
        gpu = preset_name == DEFAULT_GPU_PRESET
        expected = default_run(gpu)[2]
        if not gpu:
            print("train.py: full paper run on a GPU: python train.py --preset paper "
                  f"--algo {config.agent.algo} --task {config.env.task} "
                  f"--out runs/{config.agent.algo}_{config.env.task}",
                  flush=True)
    print(outcome_line(rows, out, expected), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
