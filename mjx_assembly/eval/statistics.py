"""Table 4's figures of one evaluation from its per-trial records."""

from __future__ import annotations

from typing import Any

import numpy as np

from mjx_assembly.names import FAILURE_REASONS, OUTCOMES


def summarize(records: dict[str, np.ndarray], control_dt: float) -> dict[str, Any]:
    """Table 4 figures of one evaluation. Times are simulated seconds (steps x ΔT).

    The standard deviation is the sample std (ddof=1) of the successful trials' times; 0 with one
    success and None with none.
    """
    n = int(records["success"].shape[0])
    success = records["success"].astype(bool)
    times = records["length"][success].astype(np.float64) * control_dt
    n_success = int(success.sum())
    counts = {o: int(records[o].astype(bool).sum()) for o in OUTCOMES}
    rate = lambda k: counts[k] / n if n else None
    out: dict[str, Any] = {
        "trials": n,
        "successes": n_success,
        "success_rate": n_success / n if n else None,
        "time_per_assembly_s": float(times.mean()) if n_success else None,
        "time_std_s": (float(times.std(ddof=1)) if n_success > 1 else 0.0) if n_success else None,
        "time_min_s": float(times.min()) if n_success else None,
        "time_max_s": float(times.max()) if n_success else None,
        "collision_rate": rate("collision"),
        "out_of_workspace_rate": rate("out_of_workspace"),
        "timeout_rate": rate("timeout"),
        "nan_rate": rate("nan"),
        "nan_action_rate": rate("nan_action"),
        "failures": {k: counts[k] for k in FAILURE_REASONS},
        "mean_episode_length_steps": float(records["length"].mean()) if n else None,
        "mean_return": float(records["return"].mean()) if n else None,
        "max_force_rate": float(records["max_force_rate"].max()) if n else None,
        "max_torque_rate": float(records["max_torque_rate"].max()) if n else None,
        "mean_return_by_term": {k[len("sum/reward/"):]: float(v.mean())
                                for k, v in records.items() if k.startswith("sum/reward/")},
    }
    return out
