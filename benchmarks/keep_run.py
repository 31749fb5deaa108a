"""Keep a train.py run under benchmarks/ small enough to travel with every device call.

    python benchmarks/keep_run.py RUN_DIR DEST_DIR [--all-keys]

Writes DEST_DIR/config.json and DEST_DIR/metrics.jsonl.gz (which ``plots.load_run``,
``learn_summary.py`` and ``ablation_table.py`` read in place of metrics.jsonl). By default only the
keys those summaries and the success/collision curves read are kept (``SUMMARY_KEYS``): a 200-chunk
three-seed ``cpu_rl`` run is then ~13 kB instead of ~115 kB gzipped with every key, and the device
call carries the whole tracked tree (64 MiB in all, wheels included). ``--all-keys`` keeps every key.
"""

from __future__ import annotations

import argparse
import gzip
import json
import os
import shutil

from mjx_assembly.train.logs import PACKED_METRICS_FILE, read_metrics

SUMMARY_KEYS = ("chunk", "episodes", "env_steps", "wall_time", "greedy_success_rate",
                "curriculum_difficulty", "success_rate", "collision_rate", "mean_episode_return",
                "learner_success_rate")
"""What learn_summary.py, ablation_table.py and the success curves read."""


def keep_run(run_dir: str, dest: str, keys: tuple[str, ...] | None = SUMMARY_KEYS) -> str:
    """Copy ``run_dir``'s config.json and its metrics (only ``keys``; all if None) gzipped to
    ``dest``; returns the path of the metrics file written."""
    rows = read_metrics(run_dir)
    os.makedirs(dest, exist_ok=True)
    shutil.copyfile(os.path.join(run_dir, "config.json"), os.path.join(dest, "config.json"))
    out = os.path.join(dest, PACKED_METRICS_FILE)
    with gzip.open(out, "wt") as g:
        for row in rows:
            if keys is not None:
                row = {k: row[k] for k in keys if k in row}
            g.write(json.dumps(row) + "\n")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir")
    parser.add_argument("dest")
    parser.add_argument("--all-keys", action="store_true", help="keep every metrics key")
    args = parser.parse_args()
    path = keep_run(args.run_dir, args.dest, None if args.all_keys else SUMMARY_KEYS)
    print(f"keep_run: wrote {path} ({os.path.getsize(path):,} bytes)")


if __name__ == "__main__":
    main()
