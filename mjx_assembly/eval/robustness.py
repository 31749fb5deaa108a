"""Robustness to an uncertain hole pose: success, collision and time per assembly over a grid of
pose error sizes, several policies side by side (``eval.py --robustness``).

A cell is (lateral error mm, angular error deg): every trial of the cell has exactly that error,
the lateral offset in a direction drawn per trial in the observed hole's plane and the tilt of the
hole axis about an axis drawn per trial in that plane (``EnvConfig.hole_lateral_error``,
``hole_tilt_error``, ``pose_error_distribution='fixed'``). The sizes are inputs of the compiled
rollout (``AssemblyEnv.reset_with_hole(pose_error=...)``), so one compile per policy serves the
whole grid, and all of a grid's trials run as one batch.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mjx_assembly.configs import ConfigError
from mjx_assembly.env.config import EnvConfig
from mjx_assembly.eval.tables import _fmt, _pct, _unique, markdown_table, text_table

LATERAL_MM = (0.0, 0.25, 0.5, 1.0, 2.0)
"""Lateral error sizes of the default grid, mm."""

ANGULAR_DEG = (0.0, 0.5, 1.0, 2.0)
"""Angular error sizes of the default grid, degrees."""


def grid_cells(lateral_mm=LATERAL_MM, angular_deg=ANGULAR_DEG, full: bool = False
               ) -> list[tuple[float, float]]:
    """The cells (mm, deg) of a grid: each size alone with the other at 0 (``full=False``: the
    two axes of the table, sharing (0, 0)), or every combination."""
    lateral, angular = [float(x) for x in lateral_mm], [float(x) for x in angular_deg]
    if any(x < 0 for x in lateral + angular):
        raise ConfigError(f"pose error sizes must be >= 0, got {lateral} mm and {angular} deg")
    if full:
        cells = [(m, d) for d in angular for m in lateral]
    else:
        cells = [(m, 0.0) for m in lateral] + [(0.0, d) for d in angular]
    return list(dict.fromkeys(cells))


def with_pose_error(config: EnvConfig, lateral_mm: float, angular_deg: float) -> EnvConfig:
    """``config`` with every episode's hole pose error of exactly these sizes (random direction)."""
    return config.replace(hole_lateral_error=lateral_mm * 1e-3, hole_tilt_error=math.radians(angular_deg),
                          pose_error_distribution="fixed")


def grid_env_config(config: EnvConfig, cells: list[tuple[float, float]]) -> EnvConfig:
    """The env config that runs the whole grid: the largest sizes, so that the env draws pose
    errors at all; each trial's own size comes in through ``pose_error``."""
    return with_pose_error(config, max(m for m, _ in cells), max(d for _, d in cells))


def trial_sizes(cells: list[tuple[float, float]], trials: int) -> tuple[np.ndarray, np.ndarray]:
    """(``[cells·trials, 4]`` pose error sizes in the env's units, the cell index of each trial)."""
    sizes = np.array([[m * 1e-3, 0.0, math.radians(d), 0.0] for m, d in cells], np.float32)
    cell = np.repeat(np.arange(len(cells)), trials)
    return sizes[cell], cell


def split_records(records: dict[str, np.ndarray], cell: np.ndarray, n_cells: int) -> list[dict]:
    """Per-cell records of one grid rollout."""
    return [{k: v[cell == i] for k, v in records.items()} for i in range(n_cells)]


def cell_label(cell: tuple[float, float]) -> str:
    return f"{cell[0]:g} mm, {cell[1]:g}°"


def robustness_table(results: list[dict], task: str) -> tuple[list[list[str]], list[list[str]]]:
    """Rows: the cells; a column group per policy: success %, collision %, time per assembly (s)."""
    rows_of = [r for r in results if r["task"] == task]
    labels = _unique([r["label"] for r in rows_of])
    cells = _unique([(r["pose_error_mm"], r["pose_error_deg"]) for r in rows_of])
    groups, cols = ["Pose error (lateral, angular)", "Trials"], ["", ""]
    for label in labels:
        groups += [label] * 3
        cols += ["Success%", "Collision%", "Time per assembly(s)"]
    rows = []
    for cell in cells:
        found = {r["label"]: r["summary"] for r in rows_of
                 if (r["pose_error_mm"], r["pose_error_deg"]) == cell}
        trials = sorted({s["trials"] for s in found.values()})
        row = [cell_label(cell), "/".join(str(t) for t in trials)]
        for label in labels:
            s = found.get(label)
            row += ([_pct(s["success_rate"]), _pct(s["collision_rate"]), _fmt(s["time_per_assembly_s"], ".2f")]
                    if s else ["-", "-", "-"])
        rows.append(row)
    return [groups, cols], rows


def failure_rows(results: list[dict]) -> tuple[list[str], list[list[str]]]:
    """How each cell's failures ended, with the largest rates seen."""
    header = ["Policy", "Task", "Pose error", "Trials", "Success", "Collision", "Left workspace",
              "Timeout", "Max force rate (N/s)", "Max torque rate (N·m/s)"]
    rows = []
    for r in results:
        s, f = r["summary"], r["summary"]["failures"]
        rows.append([r["label"], r["task"], cell_label((r["pose_error_mm"], r["pose_error_deg"])),
                     str(s["trials"]), str(s["successes"]), str(f["collision"]),
                     str(f["out_of_workspace"]), str(f["timeout"]), _fmt(s["max_force_rate"], ".1f"),
                     _fmt(s["max_torque_rate"], ".3f")])
    return header, rows


def report_markdown(results: list[dict], env_notes: dict[str, str] | None = None) -> str:
    """eval.md of a robustness run: a table per task, then the failure reasons per cell."""
    parts = []
    for task in ("square", "round"):
        if any(r["task"] == task for r in results):
            header, rows = robustness_table(results, task)
            parts.append(f"## Robustness to the hole pose error, {task} hole\n\n{markdown_table(header, rows)}\n")
    header, rows = failure_rows(results)
    parts.append(f"## Failure reasons per cell (trial counts)\n\n{markdown_table(header, rows)}\n")
    parts.append("Each trial's physical hole is off the observed one by exactly the cell's sizes: the "
                 "lateral offset in a random direction in the entrance plane, the axis tilted about a "
                 "random axis in that plane. Time per assembly: mean simulated time of the successful "
                 "trials.\n")
    for note in (env_notes or {}).values():
        parts.append(note + "\n")
    return "\n".join(parts)


def report_text(results: list[dict]) -> str:
    parts = []
    for task in ("square", "round"):
        if any(r["task"] == task for r in results):
            header, rows = robustness_table(results, task)
            parts.append(f"Robustness ({task} hole):\n{text_table(header, rows)}")
    header, rows = failure_rows(results)
    parts.append(f"Failure reasons per cell:\n{text_table(header, rows)}")
    return "\n\n".join(parts)


def cell_results(base: dict[str, Any], per_cell: list[dict], cells: list[tuple[float, float]],
                 summarize, control_dt: float) -> list[dict]:
    """One result dict per cell (``base`` holds the label, policy, task, ...)."""
    return [{**base, "pose_error_mm": m, "pose_error_deg": d,
             "summary": summarize(rec, control_dt)} for (m, d), rec in zip(cells, per_cell)]
