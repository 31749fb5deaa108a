"""One markdown table for a lever sweep: per variant and seed, how far training got and what the
evaluated actor does from the paper's start.

    python benchmarks/ablation_table.py preset=runs/s30/preset no_units=runs/s30/no_units \
        --evals runs/s30/eval_toy --seeds 0 1 2

Each VARIANT=RUN_DIR is a train.py run directory (``--num-seeds`` > 1 allowed); ``--evals`` holds
one ``eval.py --experiment all --seed-index S --out EVALS/VARIANT_sS`` folder per seed (a
``VARIANT=RUN_DIR=EVAL_PREFIX`` names another prefix, e.g. ``preset=runs/s29/cmp_dmddpg=runs/s29/
eval_toy200/dmddpg``). Per seed the training columns are those of ``learn_summary.py``: the chunk
whose curriculum difficulty first reached 1 (the paper's start; else the highest difficulty), the
first chunk at >= 90% noise-free success with its episodes, and the mean noise-free success over
the last quarter; then the successes of eval.py's trials in experiments 1-4. The second table
counts the seeds at >= 95% in every experiment and pools the successes.
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np

from learn_summary import KEY, last_quarter, paper_start_chunk
from mjx_assembly.viz.plots import load_run, solved_at


def eval_counts(prefix: str, seed: int) -> list[tuple[int, int]] | None:
    """(successes, trials) per experiment in order, or None without that eval."""
    path = f"{prefix}_s{seed}/eval.json"
    if not os.path.exists(path):
        return None
    with open(path) as f:
        results = json.load(f)["results"]
    rows = sorted((r["experiment"], r["summary"]["successes"], r["summary"]["trials"]) for r in results)
    return [(s, n) for _, s, n in rows]


def seed_row(run, s: int, hit: dict | None) -> list[str]:
    m = run.metrics
    top = paper_start_chunk(m, s)
    if top is not None:
        reach = str(top)
    elif "curriculum_difficulty" in m:
        reach = f"never (max {np.nanmax(m['curriculum_difficulty'][s]):.3f})"
    else:  # no curriculum: every episode starts at the paper's pose
        reach = "no curriculum"
    first = f"{hit['chunk']:.0f} / {hit['episodes']:,.0f}" if hit else "never"
    return [reach, first, f"{last_quarter(m[KEY][s]):.3f}"]


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("variants", nargs="+", metavar="VARIANT=RUN_DIR[=EVAL_PREFIX]")
    p.add_argument("--evals", default=None, help="folder of the VARIANT_sS eval folders")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2], help="seed indices to list")
    p.add_argument("--min-rate", type=float, default=0.95, help="per-experiment rate a seed must reach")
    args = p.parse_args(argv)
    print("| variant | seed | difficulty 1 at chunk | noise-free >= 90% first: chunk / episodes "
          "| noise-free, last quarter | eval successes, experiments 1 / 2 / 3 / 4 |")
    print("|---|---|---|---|---|---|")
    pooled = []
    for item in args.variants:
        name, run_dir, *prefix = item.split("=")
        prefix = prefix[0] if prefix else os.path.join(args.evals or ".", name)
        run = load_run(run_dir)
        hits = solved_at(run, KEY, 0.9)
        passing, evaluated, total, trials = 0, 0, 0, 0
        for s in (s for s in args.seeds if s < run.num_seeds):
            counts = eval_counts(prefix, s)
            cells = " / ".join(str(k) for k, _ in counts) if counts else "-"
            print(f"| {name} | {s} | " + " | ".join(seed_row(run, s, hits[s])) + f" | {cells} |")
            if counts is None:
                continue
            evaluated += 1
            passing += all(k >= args.min_rate * n for k, n in counts)
            total += sum(k for k, _ in counts)
            trials += sum(n for _, n in counts)
        pooled.append((name, passing, evaluated, total, trials))
    print()
    print(f"| variant | seeds at >= {args.min_rate:.0%} in every experiment | successes pooled |")
    print("|---|---|---|")
    for name, passing, evaluated, total, trials in pooled:
        print(f"| {name} | {passing} of {evaluated} | {total:,} of {trials:,} |")


if __name__ == "__main__":
    main()
