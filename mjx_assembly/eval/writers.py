"""What an evaluation writes: eval.json, eval.md and trials.csv, into a folder that holds no earlier one."""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import time

import numpy as np

from mjx_assembly.env.config import EnvConfig
from mjx_assembly.eval.tables import report_markdown
from mjx_assembly.names import OUTCOMES


EVAL_FILES = ("eval.json", "eval.md", "trials.csv")


def trial_rows(result: dict, records: dict[str, np.ndarray], control_dt: float) -> list[dict]:
    """One CSV row per trial of one evaluation."""
    n = records["success"].shape[0]
    rows = []
    for i in range(n):
        outcome = next(o for o in OUTCOMES if records[o][i]) if any(records[o][i] for o in OUTCOMES) \
            else "timeout"
        row = {"label": result["label"], "run": result.get("run") or "", "task": result["task"],
               "experiment": result["experiment"], "trial": i, "outcome": outcome,
               "steps": int(records["length"][i]),
               "time_s": round(float(records["length"][i]) * control_dt, 6),
               "return": float(records["return"][i])}
        if "nan_action_steps" in records:
            row["nan_action_steps"] = int(records["nan_action_steps"][i])
        if "seed" in records:
            row["seed"] = int(records["seed"][i])
        for k in ("hole_x", "hole_y", "hole_z", "hole_tilt_deg", "max_force_rate", "max_torque_rate",
                  "final_lateral_error", "final_orientation_error", "final_depth", "pose_error_mm",
                  "pose_error_deg"):
            if k in records:
                row[k] = float(records[k][i])
        for k, v in records.items():
            if k.startswith("sum/reward/"):
                row["return/" + k[len("sum/reward/"):]] = float(v[i])
        rows.append(row)
    return rows


def write_outputs(out_dir: str, results: list[dict], trial_table: list[dict], meta: dict,
                  experiments: list[int], with_table6: bool = True,
                  markdown: str | None = None) -> dict[str, str]:
    """eval.json (every figure with its config and checkpoint), eval.md (``markdown`` if given,
    else the Table 4/6 report), trials.csv."""
    os.makedirs(out_dir, exist_ok=True)
    paths = {k: os.path.join(out_dir, k) for k in ("eval.json", "eval.md", "trials.csv")}
    with open(paths["eval.json"], "w") as f:
        json.dump({**meta, "results": results}, f, indent=2, default=_json_default)
    with open(paths["eval.md"], "w") as f:
        f.write(markdown if markdown is not None else report_markdown(results, experiments,
                                                                     with_table6=with_table6))
    fields = list(dict.fromkeys(k for row in trial_table for k in row))
    with open(paths["trials.csv"], "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=fields)
        writer.writeheader()
        writer.writerows(trial_table)
    return paths


def default_out_dir(run_dirs: list[str], with_expert: bool = False, root: str = "runs/eval") -> str:
    """A folder for a new evaluation that does not exist yet: ``root/<names>_<date-time>``, the
    names those of the run directories (and ``expert``), never one that already holds an eval."""
    names = [os.path.basename(os.path.normpath(d)) for d in run_dirs] + (["expert"] if with_expert else [])
    base = os.path.join(root, f"{'+'.join(names) or 'expert'}_{time.strftime('%Y%m%d-%H%M%S')}")
    out, n = base, 1
    while os.path.exists(out):  # two evaluations started within a second
        n += 1
        out = f"{base}_{n}"
    return out


def check_out_dir(out_dir: str, overwrite: bool = False) -> str | None:
    """Why ``out_dir`` must not receive an evaluation (one line starting with its path), or None.
    An earlier evaluation there is only replaced with ``overwrite``."""
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        return f"{out_dir} is a file, not a directory"
    found = [n for n in EVAL_FILES if os.path.exists(os.path.join(out_dir, n))]
    if found and not overwrite:
        return (f"{out_dir} already holds an evaluation ({', '.join(found)}): pass --overwrite to "
                "replace it, or another --out")
    probe = out_dir
    while not os.path.exists(probe):
        probe = os.path.dirname(probe) or "."
    if not os.access(probe, os.W_OK):
        return f"{out_dir} is not writable"
    return None


def _json_default(obj):
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if dataclasses.is_dataclass(obj):
        return dataclasses.asdict(obj)
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


def config_dict(config: EnvConfig) -> dict:
    return dataclasses.asdict(config)
