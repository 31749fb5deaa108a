"""Why an angular hole-pose error defeats the force-guided search: the first touch of the bore's wall.

MJX contact physics, square hole, the expert + F/T search (``mjx_assembly/env/search.py``) with the
physical hole's axis tilted ``--tilt-deg`` off the observed one (direction drawn per trial). For
each in-bore descent speed (``SearchConfig.bore_speed``) it prints every trial's outcome, the depth
at which the episode ended, and the force and moment rates of the last steps: the reading is zero
until the shaft's tip meets the wall, and that first touch alone is what trips the collision test.

    python benchmarks/tilt_probe.py --admittance
    python benchmarks/tilt_probe.py --admittance --speeds 0.1 --env "admittance_damping=[100,2]"
    python benchmarks/tilt_probe.py --admittance --env torque_rate_limit=5
    python benchmarks/tilt_probe.py --admittance --speeds 2 --slow-depth 20 --slow-speed 0.1 \
        --follow-wall 0.2 --env contact_friction=0.3      # the search that turns the shaft
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np

from mjx_assembly.cli_fields import parse_assignments
from mjx_assembly.env.assembly import make_env
from mjx_assembly.env.search import SearchConfig, make_search
from mjx_assembly.eval.rollout import rollout


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tilt-deg", type=float, default=1.0, help="angular pose error, degrees")
    p.add_argument("--admittance", action="store_true")
    p.add_argument("--speeds", default="2,0.5,0.2,0.1,0.05", help="in-bore descent, mm/step")
    p.add_argument("--slow-depth", type=float, default=None,
                   help="SearchConfig.slow_bore_depth, mm: below it the descent is --slow-speed")
    p.add_argument("--slow-speed", type=float, default=0.04, help="mm/step")
    p.add_argument("--follow-wall", type=float, default=0.0, help="SearchConfig.follow_wall")
    p.add_argument("--search", action="append", default=[], metavar="FIELD=VALUE",
                   help="SearchConfig override, as eval.py's --search")
    p.add_argument("--trials", type=int, default=4)
    p.add_argument("--steps", type=int, default=1000, help="step limit (EnvConfig's default: 100 s)")
    p.add_argument("--last", type=int, default=3, help="steps printed before each trial's end")
    p.add_argument("--env", action="append", default=[], metavar="FIELD=VALUE",
                   help="EnvConfig override, as train.py's --env")
    args = p.parse_args()

    env = make_env(task="square", hole_tilt_error=float(np.radians(args.tilt_deg)),
                   admittance=args.admittance, max_episode_steps=args.steps,
                   **dict(parse_assignments(p, args.env, "--env")))
    keys = jax.random.split(jax.random.PRNGKey(0), args.trials)
    print(f"tilt error {args.tilt_deg}°, admittance {args.admittance}, "
          f"limits {env.config.force_rate_limit} N/s, {env.config.torque_rate_limit} N·m/s")
    slow = {} if args.slow_depth is None else dict(slow_bore_depth=args.slow_depth * 1e-3,
                                                    slow_bore_speed=args.slow_speed * 1e-3)
    search_over = dict(parse_assignments(p, args.search, "--search"))
    for speed in (float(v) for v in args.speeds.split(",")):
        policy = make_search(env, SearchConfig(bore_speed=speed * 1e-3, follow_wall=args.follow_wall,
                                               **slow, **search_over))
        t0 = time.time()
        rec, trace = rollout(env, policy, keys, args.steps, 50, record=True)
        outcome = ["success" if s else "collision" if c else "timeout"
                   for s, c in zip(rec["success"], rec["collision"])]
        print(f"\nbore speed {speed} mm/step ({time.time() - t0:.0f} s with compile)")
        for i in range(args.trials):
            n = int(rec["length"][i])
            print(f"  trial {i}: {outcome[i]} at step {n}, depth {rec['final_depth'][i] * 1e3:.1f} mm, "
                  f"max rates {rec['max_force_rate'][i]:.2f} N/s, {rec['max_torque_rate'][i]:.3f} N·m/s")
            for s in range(max(0, n - args.last), n):
                print(f"    step {s}: depth {trace['depth'][i, s] * 1e3:6.2f} mm, lateral "
                      f"{trace['lateral_error'][i, s] * 1e3:.3f} mm, orientation "
                      f"{np.degrees(trace['orientation_error'][i, s]):.3f}°, rates "
                      f"{trace['force_rate'][i, s]:.2f} N/s, {trace['torque_rate'][i, s]:.3f} N·m/s")


if __name__ == "__main__":
    main()
