"""Where a learned actor goes: a per-step trace of its noise-free trials from the paper's start.

The eval's tables say how trials end; this says what the shaft did on the way: every N-th step's
height above the physical hole's entrance plane, distance from its axis, orientation error, the
F/T rates, the step's reward with its shaping part, and how far the tip the servos are told
(the servo targets' forward kinematics) lies from the tip the encoders read. The env is the evaluation's
(``eval_env_config``: the run's training env at an experiment's test conditions), with the physical
hole ``--pose-error-mm`` / ``--pose-error-deg`` off the observed one and ``--env`` fields on top
(``--env ft_noise_force=1.0`` puts back the F/T noise a run trained with), as ``eval.py``'s flags.

    python benchmarks/actor_trace.py runs/unc_square_s0/policy --pose-error-mm 1 --steps 400
"""

from __future__ import annotations

import argparse

import jax
import jax.numpy as jnp
import numpy as np

from mjx_assembly.cli_fields import parse_assignments
from mjx_assembly.env import kinematics
from mjx_assembly.env.assembly import make_env
from mjx_assembly.eval.config import eval_env_config
from mjx_assembly.eval.policies import load_run
from mjx_assembly.eval.robustness import with_pose_error
from mjx_assembly.eval.rollout import rollout
from mjx_assembly.names import OUTCOMES


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("checkpoint", help="a run directory or an exported policy folder")
    p.add_argument("--experiment", type=int, default=1)
    p.add_argument("--pose-error-mm", type=float, default=0.0)
    p.add_argument("--pose-error-deg", type=float, default=0.0)
    p.add_argument("--trials", type=int, default=2)
    p.add_argument("--steps", type=int, default=400, help="step limit")
    p.add_argument("--every", type=int, default=25, help="print every N-th step")
    p.add_argument("--from-step", type=int, default=0, help="print from this step on")
    p.add_argument("--env", action="append", default=[], metavar="FIELD=JSON",
                   help="an EnvConfig field on top of the experiment's test conditions, as eval.py's --env")
    args = p.parse_args()

    run = load_run(args.checkpoint)
    cfg = eval_env_config(run.train_config.env, args.experiment).replace(
        max_episode_steps=args.steps, **dict(parse_assignments(p, args.env, "--env")))
    if args.pose_error_mm or args.pose_error_deg:
        cfg = with_pose_error(cfg, args.pose_error_mm, args.pose_error_deg)
    env = make_env(cfg)
    keys = jax.random.split(jax.random.PRNGKey(0), args.trials)
    rec, trace = rollout(env, run.policy(), keys, args.steps, record=True)
    tip_pos, _ = jax.vmap(jax.vmap(kinematics.tip_pose))(env.joint_angles_of(jnp.asarray(trace["qpos"])))
    target_pos, _ = jax.vmap(jax.vmap(kinematics.tip_pose))(jnp.asarray(trace["target"]))
    # Where the servos are told to put the tip against where the encoders put it: the tracking
    # error (with admittance, the compliance offset too), sideways and along the world vertical,
    # which is the hole axis of experiment 1 up to the pose error.
    gap = np.asarray(target_pos) - np.asarray(tip_pos)
    gap_side, gap_up = np.linalg.norm(gap[..., :2], axis=-1), gap[..., 2]
    hole = np.stack([rec["hole_x"], rec["hole_y"], rec["hole_z"]], axis=-1)
    # Height along the world vertical: the physical hole is tilted by at most the pose error.
    height = np.asarray(tip_pos)[..., 2] - hole[:, None, 2]
    for i in range(args.trials):
        outcome = next((o for o in OUTCOMES if rec[o][i]), "?")
        n = int(rec["length"][i])
        print(f"trial {i}: {outcome} after {n} steps, return {rec['return'][i]:.1f} "
              f"(shaping {rec['sum/reward/shaping'][i]:.1f})")
        for t in sorted(set(range(args.from_step, n, args.every)) | {n - 1}):
            print(f"  step {t:4d}: height {height[i, t] * 1e3:8.2f} mm, lateral "
                  f"{trace['lateral_error'][i, t] * 1e3:8.3f} mm, orientation "
                  f"{np.degrees(trace['orientation_error'][i, t]):7.2f}°, servo target off by "
                  f"{gap_side[i, t] * 1e3:6.3f} mm sideways {gap_up[i, t] * 1e3:7.2f} mm up, rates "
                  f"{trace['force_rate'][i, t]:6.2f} N/s {trace['torque_rate'][i, t]:6.3f} N·m/s, "
                  f"reward {trace['reward'][i, t]:7.3f} (shaping {trace['reward/shaping'][i, t]:7.3f})")


if __name__ == "__main__":
    main()
