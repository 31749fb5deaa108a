"""Watch a trained policy: a deterministic rollout played in MuJoCo's interactive viewer, or, where
no window can open (SSH, CI, a container), written as a GIF with eval.py's side panel.

    python -m mjx_assembly.view --checkpoint checkpoints/dmddpg_square
    python -m mjx_assembly.view --checkpoint checkpoints/dmddpg_square --backend mjx --trials 2
    python -m mjx_assembly.view --checkpoint runs/x --gif rollout.gif     # never opens a window

The rollout is computed first (the same jitted rollout as eval.py, at the paper's test
conditions) and then replayed at real time (one env step is ``control_dt``), looping until the
viewer window is closed.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import jax
import mujoco
import mujoco.viewer
import numpy as np

from mjx_assembly.cli_fields import OneLineParser
from mjx_assembly.console import RolloutProgress
from mjx_assembly.env.assembly import make_env
from mjx_assembly.configs import ConfigError
from mjx_assembly.env.config import EXPERIMENTS
from mjx_assembly.env.scene import JOINT_NAMES
from mjx_assembly.eval.config import EvalError, eval_env_config
from mjx_assembly.eval.policies import load_run
from mjx_assembly.eval.rollout import rollout
from mjx_assembly.names import OUTCOMES, display_name
from mjx_assembly.viz import video


def build_parser() -> OneLineParser:
    p = OneLineParser(prog="python -m mjx_assembly.view", label="view", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", required=True, metavar="RUN_DIR",
                   help="a train.py run directory or an exported actor (config.json + checkpoints/)")
    p.add_argument("--step", type=int, default=None, help="checkpoint step (default: the latest)")
    p.add_argument("--seed-index", type=int, default=0, help="with a --num-seeds run: which seed")
    p.add_argument("--task", choices=("square", "round"), default=None, help="default: the run's")
    p.add_argument("--experiment", type=int, choices=EXPERIMENTS, default=1,
                   help="Sec 5.3 hole pose: 1 fixed, 2 position varied, 3 tilted 45°, 4 both; "
                        "5 the hole anywhere")
    p.add_argument("--backend", choices=("mjx", "kinematic"), default=None,
                   help="env physics (default: the run's)")
    p.add_argument("--trials", type=int, default=1, help="rollouts, one after another")
    p.add_argument("--seed", type=int, default=0, help="PRNG seed of the hole poses")
    p.add_argument("--gif", default=None, metavar="FILE.gif",
                   help="write this GIF instead of opening the viewer (default without a display: "
                        "<run name>_rollout.gif here)")
    p.add_argument("--camera", default="closeup", help="camera of the GIF (closeup, overview)")
    return p


def display_available() -> bool:
    """Whether an interactive window can open: an X or Wayland display on Linux. (macOS needs
    ``mjpython`` for the viewer, so GIFs there unless run under it.)"""
    if sys.platform == "darwin":
        return "mjpython" in os.path.basename(sys.executable)
    if sys.platform.startswith("win"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def play(env, traces: dict, records: dict, trials: int) -> None:
    """Replay recorded trials in ``mujoco.viewer`` at real time until its window closes."""
    model = env.mj_model
    data = mujoco.MjData(model)
    adr = [model.jnt_qposadr[model.joint(n).id] for n in JOINT_NAMES]
    dt = float(env.config.control_dt)
    with mujoco.viewer.launch_passive(model, data) as viewer:
        while viewer.is_running():
            for trial in range(trials):
                for k in np.flatnonzero(traces["live"][trial]):
                    qpos = np.asarray(traces["qpos"][trial, k])
                    if qpos.shape[0] == model.nq:
                        data.qpos[:] = qpos
                    else:
                        data.qpos[adr] = qpos
                    data.mocap_pos[:] = np.asarray(traces["mocap_pos"][trial, k]).reshape(data.mocap_pos.shape)
                    data.mocap_quat[:] = np.asarray(traces["mocap_quat"][trial, k]).reshape(data.mocap_quat.shape)
                    mujoco.mj_forward(model, data)
                    viewer.sync()
                    time.sleep(dt)
                    if not viewer.is_running():
                        return
                time.sleep(1.0)  # hold the final pose a moment between trials


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.trials < 1:
        build_parser().error(f"--trials must be >= 1, got {args.trials}")
    if args.gif is not None and not args.gif.lower().endswith(".gif"):
        build_parser().error(f"--gif must end in .gif, got {args.gif!r}")
    interactive = args.gif is None and display_available()
    if not interactive:
        try:
            video.select_gl_backend()  # before mujoco creates a context
        except video.RenderError as e:
            sys.stderr.write(f"view: error: {e}\n")
            return 2

    try:
        run = load_run(args.checkpoint, step=args.step)
        if not 0 <= args.seed_index < run.num_seeds:
            raise EvalError(f"--seed-index {args.seed_index} out of range (run has {run.num_seeds} "
                               "seed(s))")
        base = run.train_config.env
        if args.backend:
            base = base.replace(backend=args.backend)
        env_cfg = eval_env_config(base, args.experiment, task=args.task)
        env = make_env(env_cfg)
    except (EvalError, ConfigError) as e:
        sys.stderr.write(f"view: error: {e}\n")
        return 2
    policy = run.policy(args.seed_index)
    title = f"{display_name(run.train_config.agent.algo)} | {env_cfg.task} | experiment {args.experiment}"

    if not interactive:
        why = "" if args.gif else "no display found (DISPLAY unset): "
        return _write_gif(args, env, policy, title, why)

    keys = jax.random.split(jax.random.PRNGKey(args.seed), args.trials)
    max_steps = env.config.max_episode_steps
    bar = RolloutProgress(f"view: {title}", -(-max_steps // 25) * 25)
    try:
        records, traces = rollout(env, policy, keys, max_steps, chunk_steps=25, record=True,
                                  on_chunk=bar.update)
    finally:
        bar.close()
    outcomes = [next((o for o in OUTCOMES if records[o][i]), "running") for i in range(args.trials)]
    print(f"view: outcomes {', '.join(outcomes)}; playing in the MuJoCo viewer (close it to quit)",
          flush=True)
    try:
        play(env, traces, records, args.trials)
    except Exception as e:  # a display variable without a usable GL window (e.g. a dead X forward)
        message = " ".join(str(e).split())[:200]
        return _write_gif(args, env, policy, title, f"the viewer cannot open ({message}): ")
    return 0


def _write_gif(args, env, policy, title: str, why: str) -> int:
    path = args.gif or f"{os.path.basename(os.path.normpath(args.checkpoint))}_rollout.gif"
    print(f"view: {why}rendering {args.trials} rollout(s) to {path} ...", flush=True)
    try:
        video.select_gl_backend()
        video.render_rollouts(env, policy, path, trials=args.trials, seed=args.seed,
                              camera=args.camera, title=title, progress="view")
    except video.RenderError as e:
        sys.stderr.write(f"view: error: {e}\n")
        return 2
    print(f"view: wrote {path}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
