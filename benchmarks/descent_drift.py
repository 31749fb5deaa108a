"""How far a saturated descent along the told hole axis drifts sideways, per action step.

An actor that wants to go straight down the bore sends (0, 0, -1, 0, 0, 0): the env turns that
hole-frame twist into a damped-least-squares joint step (``cartesian_damping``), which does not
move the tip exactly along the axis. Whatever sideways motion it adds the actor has to cancel
with its lateral action, whose unit near the axis is ``fine_lateral_step``. This draws hole poses
from a run's training ranges, puts the tip on the axis at ``--depth`` below the entrance, aligned,
and prints the sideways drift of one full descent step for each joint step in ``STEPS`` (the damped
one, with ``cartesian_refinement`` and with ``cartesian_newton``), against the lateral action unit
there (pure kinematics: no physics, no walls).

    python benchmarks/descent_drift.py benchmarks/gpu_2026-12-25_s40/uncertain_staged_error/config.json
"""

from __future__ import annotations

import argparse
import json

import jax
import jax.numpy as jnp
import numpy as np

from mjx_assembly.env import kinematics
from mjx_assembly.env.assembly import make_env
from mjx_assembly.env.config import EnvConfig
from mjx_assembly.train.config import TrainConfig

STEPS: dict[str, tuple[int, int]] = {
    "damped": (0, 0),
    "refinement 1": (1, 0),
    "refinement 2": (2, 0),
    "newton 1": (0, 1),
    "refinement 1, newton 1": (1, 1),
}
"""The joint steps compared, by name: (``cartesian_refinement``, ``cartesian_newton``)."""


def descent_drift(base: EnvConfig, num_poses: int, depth: float, seed: int = 0,
                  steps: tuple[str, ...] = tuple(STEPS)) -> dict[str, np.ndarray]:
    """Per pose: the sideways drift (m) and axial travel (m) of one full descent step for each
    joint step in ``steps`` (keys ``drift/NAME``, ``travel/NAME``), and the lateral action unit
    there (``unit``), with the tip aligned on the axis ``depth`` below the entrance."""
    envs = {name: make_env(base, cartesian_refinement=STEPS[name][0], cartesian_newton=STEPS[name][1])
            for name in steps}
    env0 = make_env(base)
    keys = jax.random.split(jax.random.PRNGKey(seed), num_poses)
    down = jnp.zeros(6).at[2].set(-1.0)
    # The seed the env solves its own curriculum starts from: aligned above the nominal hole.
    seed_qpos = jnp.asarray(env0._nominal_aligned_qpos())
    out: dict[str, list[float]] = {"unit": []}
    for pos, quat in (env0.sample_hole(k) for k in keys):
        rot = kinematics.quaternion_to_rotation(quat)
        q, _, _ = kinematics.inverse_kinematics(pos - depth * rot[:, 2], rot,
                                                seed_qpos, iterations=60)
        tip0 = kinematics.tip_pose(q)[0]
        out["unit"].append(float(env0.twist_per_action(q, pos, rot)[0]))
        for name, env in envs.items():
            # In the told hole frame: x, y sideways, z along the axis (descent is -z).
            rel = rot.T @ (kinematics.tip_pose(q + env.joint_step_of(down, q, pos, rot))[0] - tip0)
            out.setdefault(f"drift/{name}", []).append(float(jnp.linalg.norm(rel[:2])))
            out.setdefault(f"travel/{name}", []).append(float(-rel[2]))
    return {name: np.asarray(v) for name, v in out.items()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("config", help="a run's config.json")
    p.add_argument("--poses", type=int, default=64, help="hole poses drawn from the run's ranges")
    p.add_argument("--depth", type=float, nargs="+", default=[0.0, 0.02, 0.05],
                   help="tip depths below the entrance, m")
    p.add_argument("--steps", nargs="+", default=list(STEPS), choices=list(STEPS),
                   help="joint steps to compare")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    with open(args.config) as f:
        run = TrainConfig.from_dict(json.load(f)["config"])
    # The joint step is kinematics alone: the error, the wrench and the backend do not enter it.
    base = run.env
    print(f"{args.poses} hole poses from {args.config}: cartesian_damping "
          f"{base.cartesian_damping}, fine_lateral_step {base.fine_lateral_step * 1e3:.2f} mm, "
          f"max_translation_step {base.max_translation_step * 1e3:.1f} mm")
    print("depth mm | joint step | sideways drift of one descent step, mm: median / p90 / max | "
          "axial travel, mm (median) | lateral unit, mm (median)")
    for depth in args.depth:
        r = descent_drift(base, args.poses, depth, args.seed, tuple(args.steps))
        for name in args.steps:
            d = r[f"drift/{name}"] * 1e3
            print(f"{depth * 1e3:8.0f} | {name} | {np.median(d):.4f} / {np.quantile(d, 0.9):.4f} / "
                  f"{d.max():.4f} | {np.median(r[f'travel/{name}']) * 1e3:.3f} | "
                  f"{np.median(r['unit']) * 1e3:.2f}")


if __name__ == "__main__":
    main()
