"""Does the paper's collision test (50 N/s, 0.5 N·m/s over one 0.1 s step) leave room for a
contact search? MJX contact physics, scripted motions, one env per row.

Two motions, the shaft aligned with the observed hole and lowered from 20 mm above it:

- descent: the physical hole lies ``--descent-error`` off sideways, so the shaft lands on the top
  face (rim); the last millimetre and on is run at a constant speed v (mm per 0.1 s step), pushing
  on after first contact until the test ends the episode or the run does. Shows the force and
  moment rates of the landing.
- slide: lateral error ``--slide-error``; lowered at ``--slide-speed`` until the force reaches F_n,
  then moved sideways towards the true axis at ``--slide-speed`` holding that height, until the
  shaft drops in. Shows the rates of sliding in contact and of the release when it drops.

    python benchmarks/contact_probe.py --task square
    python benchmarks/contact_probe.py --task square --admittance
    python benchmarks/contact_probe.py --task square --admittance --chamfer 0.001
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_assembly.env import kinematics
from mjx_assembly.env.assembly import full_float32, make_env

ALIGNED_20MM = (0.0, 0.30343, -0.27476, 0.0, 1.54214, 1.570796)
"""Joint angles with the tip aligned 20 mm above the default hole (start_qpos of issue 14)."""
CONTACT = 0.05
"""|F| reading, N, that counts as touching."""


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--task", choices=("square", "round"), default="square")
    p.add_argument("--admittance", action="store_true")
    p.add_argument("--chamfer", type=float, default=0.0, help="hole_chamfer, m")
    p.add_argument("--speeds", default="0.02,0.05,0.1,0.2,0.5,1,5", help="descent speeds, mm/step")
    p.add_argument("--forces", default="0.2,0.5,1,2,4", help="slide: normal forces F_n, N")
    p.add_argument("--descent-error", type=float, default=2.0, help="mm")
    p.add_argument("--slide-error", type=float, default=1.0, help="mm")
    p.add_argument("--slide-speed", type=float, default=0.05, help="mm/step")
    p.add_argument("--steps", type=int, default=120)
    args = p.parse_args()

    speeds = [float(v) for v in args.speeds.split(",")]
    forces = [float(v) for v in args.forces.split(",")]
    env = make_env(task=args.task, action_space="cartesian", start_qpos=ALIGNED_20MM,
                   hole_lateral_error=0.002, admittance=args.admittance, hole_chamfer=args.chamfer,
                   max_episode_steps=args.steps + 10)
    n = len(speeds) + len(forces)
    slide = jnp.asarray([0.0] * len(speeds) + [1.0] * len(forces))
    speed = jnp.asarray(speeds + [args.slide_speed] * len(forces)) * 1e-3
    f_n = jnp.asarray([0.0] * len(speeds) + forces)
    lateral = jnp.asarray([args.descent_error] * len(speeds) + [args.slide_error] * len(forces)) * 1e-3
    errors = jnp.stack([lateral, *([jnp.zeros(n)] * 3)], axis=1)

    @full_float32
    def policy(state, slide, speed, f_n):
        pos, rot = env.control_hole(state)
        tip, _ = kinematics.tip_pose(state.info["target"])
        rel = rot.T @ (tip - pos)
        reading, _ = env.wrench_reading(state)
        force = jnp.linalg.norm(reading[:3])
        # 2 mm per step down to 1 mm above the observed entrance, then v.
        dz = -jnp.clip(rel[2] - 0.001, speed, 0.002)
        # slide: hold the height once F_n is reached, and move towards the true axis while pressing.
        dz = jnp.where((slide > 0) & (force >= f_n), 0.0, dz)
        towards = state.info["hole_error"][:2] - rel[:2]
        dist = jnp.linalg.norm(towards)
        move = jnp.where((slide > 0) & (force >= 0.5 * f_n) & (dist > 1e-5),
                         towards / jnp.maximum(dist, 1e-9) * jnp.minimum(speed, dist), 0.0)
        twist = jnp.concatenate([rot @ jnp.concatenate([move, dz[None]]), jnp.zeros(3)])
        return env.action_of_twist(twist, state.info["target"], pos, rot)

    reset = jax.jit(jax.vmap(lambda k, e: env.reset_with_hole(*env.reset_inputs(k), pose_error=e)),
                    compiler_options=env.compiler_options)
    step = jax.jit(jax.vmap(lambda s, a, b, c: env.step(s, policy(s, a, b, c))),
                   compiler_options=env.compiler_options)
    t0 = time.time()
    state = reset(jax.random.split(jax.random.PRNGKey(0), n), errors)
    rows = {k: [] for k in ("force", "force_rate", "torque_rate", "done", "collision", "success", "depth",
                            "torque")}
    for _ in range(args.steps):
        state = step(state, slide, speed, f_n)
        m = state.metrics
        rows["force"].append(np.linalg.norm(np.asarray(state.info["prev_ft"][:, :3]), axis=1))
        rows["torque"].append(np.linalg.norm(np.asarray(state.info["prev_ft"][:, 3:]), axis=1))
        for k in ("force_rate", "torque_rate", "collision", "success", "depth"):
            rows[k].append(np.asarray(m[k]))
        rows["done"].append(np.asarray(state.done))
    r = {k: np.stack(v, 1) for k, v in rows.items()}  # [env, step]
    mode = ("admittance" if args.admittance else "position servos") + (
        f", chamfer {args.chamfer * 1e3:g} mm" if args.chamfer else "")
    print(f"{args.task} hole, {mode}; {time.time() - t0:.0f} s wall, {jax.devices()[0].platform}\n")

    def life(i):
        """Steps of the first episode, and how it ended."""
        done = np.flatnonzero(r["done"][i] > 0)
        end = int(done[0]) if done.size else args.steps - 1
        how = ("collision" if r["collision"][i, end] > 0 else "success" if r["success"][i, end] > 0
               else "ended" if done.size else "running")
        return end, how

    print("| descent speed (mm/step) | steps in contact | force rate at landing (N/s) | "
          "moment rate at landing (N·m/s) | largest force in contact (N) | ended |")
    print("|---|---|---|---|---|---|")
    for i, v in enumerate(speeds):
        end, how = life(i)
        touch = np.flatnonzero(r["force"][i, :end + 1] > CONTACT)
        # The step that ends a collision has its rates recorded; include it.
        if touch.size == 0 and how != "collision":
            print(f"| {v:g} | no contact in {args.steps} steps | - | - | - | {how} |")
            continue
        first = int(touch[0]) if touch.size else end
        land = slice(first, min(first + 3, end + 1))
        print(f"| {v:g} | {end - first + 1} | {r['force_rate'][i, land].max():.1f} | "
              f"{r['torque_rate'][i, land].max():.3f} | {r['force'][i, first:end + 1].max():.2f} | {how} |")
    print(f"\n(lateral error {args.descent_error:g} mm, {args.steps} steps; landing = the first three "
          "steps in contact)\n")
    print("| F_n (N) | steps sliding | largest force rate sliding (N/s) | largest moment rate sliding "
          "(N·m/s) | largest moment (N·m) | ended | depth at end (mm) |")
    print("|---|---|---|---|---|---|---|")
    for j, f in enumerate(forces):
        i = len(speeds) + j
        end, how = life(i)
        touch = np.flatnonzero(r["force"][i, :end + 1] > CONTACT)
        first = int(touch[0]) if touch.size else end
        seg = slice(first, end + 1)
        print(f"| {f:g} | {end - first + 1} | {r['force_rate'][i, seg].max():.1f} | "
              f"{r['torque_rate'][i, seg].max():.3f} | {r['torque'][i, seg].max():.3f} | {how} | "
              f"{r['depth'][i, end] * 1e3:.1f} |")
    print(f"\n(lateral error {args.slide_error:g} mm, lowered and slid at {args.slide_speed:g} mm/step; "
          f"collision test: {env.config.force_rate_limit:g} N/s, {env.config.torque_rate_limit:g} N·m/s)")


if __name__ == "__main__":
    main()
