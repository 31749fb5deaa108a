"""Training curves from run directories, as the paper plots them (Figs 11, 14, 16).

A run directory (``train.py --out``) holds ``config.json`` and ``metrics.jsonl``: one row per chunk
with the cumulative episode count ``episodes`` and, with ``--num-seeds N``, a list of N values per
key. The x axis is episodes, as in the paper. Runs are grouped by (task, label): the label is the
algorithm's name from config.json (the directory name if it has none); several seeds of a group,
from one ``--num-seeds`` run or from several run directories, are interpolated onto a common
episode grid and drawn as their mean with ±1 std shaded. One panel per task (circular, square),
one line per algorithm, which is how Figs 14 and 16 overlay DMDDPG with DDPG and MADDPG.

    python -m mjx_assembly.viz.plots runs/dmddpg_square runs/ddpg_square --out results/
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
from typing import Sequence

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from mjx_assembly.cli_fields import OneLineParser
from mjx_assembly.names import LOSS_KEYS, PLOT_TASK_TITLES, display_name
from mjx_assembly.train.config import run_identity
from mjx_assembly.train.logs import metrics_file, open_metrics

FIGURES = {
    "cumulative_average_return": "Cumulative average total reward per episode (Figs 11, 14, 16)",
    "success_collision": "Success and collision rate",
    "episode_length": "Episode length",
    "reward_terms": "Reward terms (mean per step)",
    "mean_episode_return": "Mean episode return per chunk",
    "losses": "Critic and actor losses",
}
"""Figure names written by :func:`save_figures` (``<name>.png``) and what they show."""


class PlotError(Exception):
    """A run directory cannot be plotted (missing or empty metrics.jsonl); one line."""


@dataclasses.dataclass(frozen=True)
class Run:
    """One run directory's metrics, one array per key of shape [seeds, chunks] (NaN = null)."""

    path: str
    """The run directory."""

    label: str
    """Legend label: algorithm name (config.json) or the directory name."""

    task: str | None
    """'square', 'round', or None if config.json does not say."""

    metrics: dict[str, np.ndarray]
    """key -> float array [seeds, chunks]; ``episodes`` is the x axis."""

    @property
    def num_seeds(self) -> int:
        return int(self.metrics["episodes"].shape[0])


def load_run(path: str, label: str | None = None) -> Run:
    """Read ``path/metrics.jsonl`` (and ``config.json`` if present) into a :class:`Run`.

    ``metrics.jsonl.gz`` stands in for a missing ``metrics.jsonl`` (``logs.PACKED_METRICS_FILE``:
    the shipped policies and the run folders kept under ``benchmarks/``)."""
    metrics_path = metrics_file(path)
    if metrics_path is None:
        raise PlotError(f"{path!r}: no metrics.jsonl (not a train.py run directory)")
    rows = []
    with open_metrics(metrics_path) as f:
        for n, line in enumerate(f, 1):
            if line.strip():
                try:
                    rows.append(json.loads(line))
                except json.JSONDecodeError as e:
                    raise PlotError(f"{metrics_path}: line {n} is not JSON ({e.msg})") from None
    if not rows:
        raise PlotError(f"{metrics_path}: no rows yet")
    if any("episodes" not in r for r in rows):
        raise PlotError(f"{metrics_path}: rows without 'episodes'")
    config = {}
    config_path = os.path.join(path, "config.json")
    if os.path.exists(config_path):
        try:
            with open(config_path) as f:
                config = json.load(f).get("config", {}) or {}
        except (OSError, json.JSONDecodeError, AttributeError):
            config = {}
    algo, task = run_identity(config)
    name = label or (display_name(algo) if algo else os.path.basename(os.path.normpath(path)))
    seeds = max(len(v) if isinstance(v, list) else 1 for v in rows[0].values())
    keys = list(dict.fromkeys(k for r in rows for k in r))
    metrics = {}
    for key in keys:
        values = np.full((seeds, len(rows)), np.nan)
        for j, r in enumerate(rows):
            v = r.get(key)
            if isinstance(v, list):
                values[:len(v), j] = [np.nan if x is None else float(x) for x in v]
            elif isinstance(v, (int, float)) and not isinstance(v, bool):
                values[:, j] = float(v)
        metrics[key] = values
    return Run(path=path, label=name, task=task, metrics=metrics)


def load_runs(paths: Sequence[str], labels: Sequence[str] | None = None) -> list[Run]:
    if labels is not None and len(labels) != len(paths):
        raise PlotError(f"{len(labels)} labels for {len(paths)} run directories")
    return [load_run(p, labels[i] if labels else None) for i, p in enumerate(paths)]


def group_runs(runs: Sequence[Run]) -> dict[tuple[str | None, str], list[Run]]:
    """(task, label) -> runs; the runs of one group are pooled as seeds."""
    groups: dict[tuple[str | None, str], list[Run]] = {}
    for run in runs:
        groups.setdefault((run.task, run.label), []).append(run)
    return groups


def seed_curves(runs: Sequence[Run], key: str) -> list[tuple[np.ndarray, np.ndarray]]:
    """(episodes, values) per seed of a group, NaN entries dropped."""
    out = []
    for run in runs:
        if key not in run.metrics:
            continue
        for s in range(run.num_seeds):
            x, y = run.metrics["episodes"][s], run.metrics[key][s]
            ok = np.isfinite(x) & np.isfinite(y)
            if ok.any():
                out.append((x[ok], y[ok]))
    return out


def aggregate(curves: Sequence[tuple[np.ndarray, np.ndarray]], points: int = 200,
              smooth: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Mean and std over seeds on a common episode grid: (x, mean, std); None without data.

    Each seed is interpolated onto the grid only between its first and last logged episode count,
    and every grid point averages the seeds that reached it (a seed that stopped early leaves the
    mean there instead of being extrapolated). ``smooth`` > 1 applies a moving average of that many
    chunks to each seed first.
    """
    curves = [(x, _moving_average(y, smooth)) for x, y in curves if len(x)]
    if not curves:
        return None
    if len(curves) == 1:
        x, y = curves[0]
        return x, y, np.zeros_like(y)
    lo = min(float(x[0]) for x, _ in curves)
    hi = max(float(x[-1]) for x, _ in curves)
    grid = np.linspace(lo, hi, points) if hi > lo else np.array([lo])
    stacked = np.full((len(curves), grid.size), np.nan)
    for i, (x, y) in enumerate(curves):
        inside = (grid >= x[0]) & (grid <= x[-1])
        stacked[i, inside] = np.interp(grid[inside], x, y)
    keep = np.isfinite(stacked).any(0)
    stacked, grid = stacked[:, keep], grid[keep]
    return grid, np.nanmean(stacked, 0), np.nanstd(stacked, 0)


def _moving_average(y: np.ndarray, n: int) -> np.ndarray:
    if n <= 1 or len(y) < 2:
        return y
    n = min(n, len(y))
    kernel = np.ones(n) / n
    # 'valid' part padded at the front with the running mean, so the length stays the same.
    head = np.cumsum(y[:n - 1]) / np.arange(1, n)
    return np.concatenate([head, np.convolve(y, kernel, mode="valid")])


def _tasks(runs: Sequence[Run]) -> list[str | None]:
    present = list(dict.fromkeys(r.task for r in runs))
    ordered = [t for t in ("round", "square") if t in present]
    return ordered + [t for t in present if t not in ("round", "square")]


def _colors(labels: Sequence[str]) -> dict[str, str]:
    fixed = {"DMDDPG": "tab:red", "MADDPG": "tab:blue", "DDPG": "tab:green"}
    cycle = ["tab:purple", "tab:orange", "tab:brown", "tab:pink", "tab:olive", "tab:cyan", "tab:gray"]
    out, i = {}, 0
    for label in labels:
        if label in fixed:
            out[label] = fixed[label]
        else:
            out[label] = cycle[i % len(cycle)]
            i += 1
    return out


def plot_key(ax, runs: Sequence[Run], key: str, task: str | None = "all", smooth: int = 1,
             colors: dict[str, str] | None = None, linestyle: str = "-", suffix: str = "") -> int:
    """Draw one line per label (mean over seeds, ±1 std shaded) of ``key`` for ``task``.

    Returns the number of lines drawn."""
    groups = group_runs(runs)
    colors = colors or _colors([label for _, label in groups])
    drawn = 0
    for (t, label), members in groups.items():
        if task != "all" and t != task:
            continue
        agg = aggregate(seed_curves(members, key), smooth=smooth)
        if agg is None:
            continue
        x, mean, std = agg
        seeds = len(seed_curves(members, key))
        name = f"{label}{suffix}" + (f" ({seeds} seeds)" if seeds > 1 else "")
        ax.plot(x, mean, color=colors.get(label), linestyle=linestyle, label=name, linewidth=1.5)
        if seeds > 1:
            ax.fill_between(x, mean - std, mean + std, color=colors.get(label), alpha=0.2, linewidth=0)
        drawn += 1
    return drawn


def _task_panels(runs: Sequence[Run], keys: Sequence[str], ylabels: Sequence[str], title: str,
                 smooth: int = 1, ylims: Sequence[tuple | None] | None = None,
                 overlays: dict[str, Sequence[tuple[str, str, str]]] | None = None):
    """A figure of len(keys) rows x one column per task; panels lettered (A), (B) like the paper.

    ``overlays`` maps a row's key to extra (key, linestyle, legend suffix) lines drawn in the same
    panel where the runs have that key (older runs lack it: nothing is drawn)."""
    tasks = _tasks(runs)
    colors = _colors(list(dict.fromkeys(r.label for r in runs)))
    fig, axes = plt.subplots(len(keys), len(tasks), figsize=(5.5 * len(tasks), 3.6 * len(keys)),
                             squeeze=False)
    for j, task in enumerate(tasks):
        for i, (key, ylabel) in enumerate(zip(keys, ylabels)):
            ax = axes[i][j]
            n = plot_key(ax, runs, key, task=task, smooth=smooth, colors=colors)
            for extra_key, style, suffix in (overlays or {}).get(key, ()):
                n += plot_key(ax, runs, extra_key, task=task, smooth=smooth, colors=colors,
                              linestyle=style, suffix=suffix)
            letter = chr(ord("A") + j) if len(tasks) > 1 else ""
            if i == 0:
                ax.set_title(f"({letter}) {PLOT_TASK_TITLES.get(task, task)}" if letter else PLOT_TASK_TITLES.get(task, task))
            ax.set_xlabel("Episodes")
            ax.set_ylabel(ylabel)
            ax.grid(True, alpha=0.3)
            if ylims and ylims[i] is not None:
                ax.set_ylim(*ylims[i])
            if n:
                ax.legend(fontsize=8)
            else:
                ax.text(0.5, 0.5, f"no {key} data", ha="center", va="center", transform=ax.transAxes)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def fig_cumulative_reward(runs: Sequence[Run], smooth: int = 1):
    """Figs 11/14/16: cumulative average total reward (mean return of all episodes so far)."""
    return _task_panels(runs, ["cumulative_average_return"], ["Cumulative average total reward"],
                        FIGURES["cumulative_average_return"], smooth=smooth)


def fig_success_collision(runs: Sequence[Run], smooth: int = 1):
    """Success rate and collision rate of the episodes that ended in each chunk.

    Solid: all envs (the expert's share included, with guided presets). Where the run logged them,
    dashed: the envs acting with the actor alone (``--greedy-fraction``), the curve that shows when
    the policy solves the task; dotted: the noisy learner envs."""
    overlays = {"success_rate": [("greedy_success_rate", "--", " noise-free actor"),
                                 ("learner_success_rate", ":", " noisy learner")],
                "collision_rate": [("greedy_collision_rate", "--", " noise-free actor")]}
    return _task_panels(runs, ["success_rate", "collision_rate"], ["Success rate", "Collision rate"],
                        FIGURES["success_collision"], smooth=smooth, ylims=[(-0.02, 1.02), (-0.02, 1.02)],
                        overlays=overlays)


def fig_episode_length(runs: Sequence[Run], smooth: int = 1):
    return _task_panels(runs, ["episode_length"], ["Episode length (steps)"], FIGURES["episode_length"],
                        smooth=smooth)


def fig_mean_return(runs: Sequence[Run], smooth: int = 1):
    return _task_panels(runs, ["mean_episode_return"], ["Mean episode return"],
                        FIGURES["mean_episode_return"], smooth=smooth)


def reward_term_keys(runs: Sequence[Run]) -> list[str]:
    return list(dict.fromkeys(k for r in runs for k in r.metrics if k.startswith("reward/")))


def fig_reward_terms(runs: Sequence[Run], smooth: int = 1):
    """One panel per reward term; color = algorithm, line style = task."""
    keys = reward_term_keys(runs)
    cols = min(4, max(1, len(keys)))
    rows = max(1, math.ceil(len(keys) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    colors = _colors(list(dict.fromkeys(r.label for r in runs)))
    styles = {"round": "--", "square": "-", None: "-"}
    tasks = _tasks(runs)
    for n, key in enumerate(keys):
        ax = axes[n // cols][n % cols]
        for task in tasks:
            suffix = f", {task}" if len(tasks) > 1 else ""
            plot_key(ax, runs, key, task=task, smooth=smooth, colors=colors,
                     linestyle=styles.get(task, ":"), suffix=suffix)
        ax.set_title(key.split("/", 1)[1])
        ax.set_xlabel("Episodes")
        ax.grid(True, alpha=0.3)
        if n == 0:
            ax.legend(fontsize=7)
    for n in range(len(keys), rows * cols):
        axes[n // cols][n % cols].axis("off")
    if not keys:
        axes[0][0].text(0.5, 0.5, "no reward/<term> data", ha="center", va="center")
    fig.suptitle(FIGURES["reward_terms"])
    fig.tight_layout()
    return fig


def fig_losses(runs: Sequence[Run], smooth: int = 1):
    keys = [k for k in LOSS_KEYS if any(k in r.metrics for r in runs)]
    return _task_panels(runs, keys, keys, FIGURES["losses"], smooth=smooth)


_FIGURE_FUNCS = {
    "cumulative_average_return": fig_cumulative_reward,
    "success_collision": fig_success_collision,
    "episode_length": fig_episode_length,
    "reward_terms": fig_reward_terms,
    "mean_episode_return": fig_mean_return,
    "losses": fig_losses,
}


def make_figures(runs: Sequence[Run], smooth: int = 1, names: Sequence[str] | None = None) -> dict:
    """name -> matplotlib Figure for every figure in :data:`FIGURES` (or ``names``)."""
    return {name: _FIGURE_FUNCS[name](runs, smooth=smooth) for name in (names or FIGURES)}


def save_figures(runs: Sequence[Run], out_dir: str, smooth: int = 1, dpi: int = 110) -> list[str]:
    """Write ``<out_dir>/<name>.png`` for every figure; returns the paths."""
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    for name, fig in make_figures(runs, smooth=smooth).items():
        path = os.path.join(out_dir, f"{name}.png")
        fig.savefig(path, dpi=dpi)
        plt.close(fig)
        paths.append(path)
    return paths


def solved_at(run: Run, key: str = "greedy_success_rate", threshold: float = 0.9) -> list[dict | None]:
    """Per seed, the first chunk whose ``key`` reached ``threshold``: its chunk number, wall time
    (training seconds after compilation, as train.py logs it), episodes and env steps so far; None
    for a seed that never did or a run without the key. With ``greedy_success_rate`` (the envs that
    act without noise, ``--greedy-fraction``) this is the time to solve."""
    if key not in run.metrics:
        return [None] * run.num_seeds
    out: list[dict | None] = []
    for s in range(run.num_seeds):
        hits = np.flatnonzero(np.nan_to_num(run.metrics[key][s], nan=-np.inf) >= threshold)
        if not hits.size:
            out.append(None)
            continue
        j = int(hits[0])
        out.append({name: float(run.metrics[name][s, j])
                    for name in ("chunk", "wall_time", "episodes", "env_steps") if name in run.metrics})
    return out


# -------------------------------------------------------------------------------------------- CLI

def main(argv: list[str] | None = None) -> int:
    p = OneLineParser(prog="python -m mjx_assembly.viz.plots", label="plots", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", metavar="RUN_DIR", help="train.py run directories")
    p.add_argument("--out", default="plots", help="output directory for the PNGs (default: plots)")
    p.add_argument("--labels", nargs="+", default=None,
                   help="legend label per run directory (default: algorithm from config.json)")
    p.add_argument("--smooth", type=int, default=1, help="moving average over this many chunks")
    p.add_argument("--dpi", type=int, default=110)
    p.add_argument("--solved", type=float, default=0.9,
                   help="print when each run's noise-free success rate (greedy_success_rate, logged "
                        "with train.py --greedy-fraction) first reached this (default: 0.9)")
    args = p.parse_args(argv)
    if args.smooth < 1:
        p.error(f"--smooth must be >= 1, got {args.smooth}")
    if not 0.0 < args.solved <= 1.0:
        p.error(f"--solved must be in (0, 1], got {args.solved}")
    matplotlib.use("Agg")  # files only; no display needed
    try:
        runs = load_runs(args.runs, args.labels)
    except PlotError as e:
        p.error(str(e))
    for path in save_figures(runs, args.out, smooth=args.smooth, dpi=args.dpi):
        print(f"plots: wrote {path}")
    for run in (r for r in runs if "greedy_success_rate" in r.metrics):
        for s, hit in enumerate(solved_at(run, threshold=args.solved)):
            where = f"{run.path}" + (f" seed {s}" if run.num_seeds > 1 else "")
            if hit is None:
                print(f"plots: {where}: noise-free success rate never reached {args.solved:g}")
            else:
                print(f"plots: {where}: noise-free success rate >= {args.solved:g} first in chunk "
                      f"{hit['chunk']:.0f}, {hit['wall_time']:.1f} s of training after compile, "
                      f"{hit['episodes']:,.0f} episodes, {hit['env_steps']:,.0f} env steps")
    return 0


if __name__ == "__main__":
    sys.exit(main())
