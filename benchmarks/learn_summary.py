"""Per run, when the noise-free actor first solved the task and whether it kept it.

    python benchmarks/learn_summary.py RUN_DIR [RUN_DIR ...]

Reads each run's metrics.jsonl (a train.py run directory or an export; the gzipped copy in the run
folders kept under benchmarks/ too). "Noise-free success" is
``greedy_success_rate``: the envs that act with the online actor without exploration noise and
always start at the paper's start pose. Per run and seed it prints the chunks, the first chunk at
>= 90% with its training seconds (after compilation, as train.py logs them), episodes and env steps
so far, the chunk whose curriculum difficulty first reached 1 (the paper's start; for a run never at
90%, the highest difficulty and its chunk), how many chunks
after the first 90% fell below it and the lowest of them, the last three chunks and the mean over
the last quarter.
"""

from __future__ import annotations

import argparse

import numpy as np

from mjx_assembly.viz.plots import load_run, solved_at

KEY = "greedy_success_rate"


def paper_start_chunk(metrics: dict, seed: int) -> int | None:
    """The chunk whose curriculum difficulty first reached 1 (the paper's start), else None."""
    if "curriculum_difficulty" not in metrics:
        return None
    top = np.flatnonzero(metrics["curriculum_difficulty"][seed] >= 1.0)
    return int(metrics["chunk"][seed][top[0]]) if top.size else None


def last_quarter(values: np.ndarray) -> float:
    """Mean over the last quarter of the chunks (NaN, the chunks without an episode, left out)."""
    tail = values[-max(1, len(values) // 4):]
    return float(np.nanmean(tail)) if np.isfinite(tail).any() else float("nan")


def summary(path: str) -> list[str]:
    run = load_run(path)
    m = run.metrics
    lines = []
    for s, hit in enumerate(solved_at(run, KEY, 0.9)):
        g, chunks = m[KEY][s], m["chunk"][s]
        label = f"{path} (seed index {s})" if run.num_seeds > 1 else path
        head = (f"{label}: {len(g)} chunks, {m['wall_time'][s, -1]:.0f} s, "
                f"{m['episodes'][s, -1]:.0f} episodes")
        if hit is None:
            reach = ""
            if "curriculum_difficulty" in m:  # how far a run that never solves got towards the paper's start
                d = m["curriculum_difficulty"][s]
                k = int(np.nanargmax(d))
                reach = f" | difficulty: max {d[k]:.3f} (chunk {int(chunks[k])}), last {d[-1]:.3f}"
            lines.append(f"{head} | never >= 90% (best {np.nanmax(g):.2f}){reach}")
            continue
        j = int(np.flatnonzero(chunks == hit["chunk"])[0])
        after = g[j + 1:][np.isfinite(g[j + 1:])]
        top = paper_start_chunk(m, s)
        lines.append(
            f"{head} | >= 90% first at chunk {hit['chunk']:.0f}, {hit['wall_time']:.1f} s, "
            f"{hit['episodes']:.0f} episodes, {hit['env_steps']:.0f} env steps"
            f" | difficulty 1 at chunk {top if top is not None else '-'}"
            f" | below 90% after: {int(np.sum(after < 0.9))} of {after.size}"
            f", lowest {after.min() if after.size else float('nan'):.2f}"
            f" | last 3: {', '.join(f'{x:.2f}' for x in g[-3:])}"
            f" | last quarter: {last_quarter(g):.3f}")
    return lines


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+")
    for path in p.parse_args(argv).runs:
        print("\n".join(summary(path)))


if __name__ == "__main__":
    main()
