"""Host-side run logging between chunks: metrics.jsonl, optional TensorBoard, a tqdm progress bar.

One ``metrics.jsonl`` row per chunk; the keys always present are ``names.CHUNK_KEYS`` and
``reward/<term>`` per reward term. With several seeds every learner value is a list with one entry
per seed. Values with nothing to average (no episode ended in the chunk, no update yet) are
``null``; what went non-finite is counted instead: ``nan_action_steps`` (env steps whose action was
NaN / inf, zeroed by the env), ``nonfinite_loss_steps`` (vector steps with a non-finite loss) and
``nonfinite_params`` (1 if a network parameter is NaN / inf after the chunk; train.py then stops).
"""

from __future__ import annotations

import gzip
import json
import math
import os
from typing import IO, Any, Iterable

from tqdm import tqdm


METRICS_FILE = "metrics.jsonl"
PACKED_METRICS_FILE = METRICS_FILE + ".gz"
"""The gzipped form of a run's metrics, kept where only the finished record is read (the shipped
policies under ``checkpoints/``, the run folders under ``benchmarks/``): a run's metrics shrink
about fourfold, and the repository travels whole to a GPU machine under a size limit."""


def metrics_file(run_dir: str) -> str | None:
    """The path of ``run_dir``'s metrics: ``metrics.jsonl``, else ``metrics.jsonl.gz``, else None."""
    for name in (METRICS_FILE, PACKED_METRICS_FILE):
        path = os.path.join(run_dir, name)
        if os.path.isfile(path):
            return path
    return None


def open_metrics(path: str) -> IO[str]:
    """``path`` (a metrics file, plain or gzipped by its name) opened for reading as text."""
    return gzip.open(path, "rt") if path.endswith(".gz") else open(path)


def _mean(value: Any) -> float | None:
    """Mean over seeds of a row value, ignoring nulls (None when nothing is left)."""
    values = value if isinstance(value, list) else [value]
    values = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return sum(values) / len(values) if values else None


def _total(value: Any) -> float:
    return sum(value) if isinstance(value, list) else value


class MetricsWriter:
    """Appends rows to ``run_dir/metrics.jsonl``; mirrors scalars to TensorBoard if available."""

    def __init__(self, run_dir: str, tensorboard: bool = True, resume_from_chunk: int | None = None):
        self.path = os.path.join(run_dir, METRICS_FILE)
        if resume_from_chunk is not None:
            self._truncate(run_dir, resume_from_chunk)
        self._file = open(self.path, "a")
        self._tb = None
        self.note = None
        """Why no TensorBoard events are written although they were asked for, else None."""
        if tensorboard:
            try:  # optional: imported only when asked for, and its absence is a note, not an error
                from tensorboardX import SummaryWriter
            except ImportError:
                self.note = ('no TensorBoard events: tensorboardX is not installed '
                             '(pip install -e ".[tensorboard]"); metrics.jsonl has every value')
            else:
                self._tb = SummaryWriter(os.path.join(run_dir, "tensorboard"))

    def _truncate(self, run_dir: str, last_chunk: int) -> None:
        """Drop rows after the checkpoint a run resumes from, so that no chunk appears twice. A
        packed record (only ``metrics.jsonl.gz``, as the shipped policies keep it) is written out
        plain, so that the resumed run appends to its own record rather than starting a second."""
        source = metrics_file(run_dir)
        if source is None:
            return
        with open_metrics(source) as f:
            # A last line without its newline is a row cut short by a kill: drop it with the rest.
            rows = [line for line in f if line.endswith("\n") and line.strip()
                    and json.loads(line)["chunk"] <= last_chunk]
        with open(self.path, "w") as f:
            f.writelines(rows)
        if source != self.path:
            os.remove(source)

    def write(self, row: dict) -> None:
        self._file.write(json.dumps(row) + "\n")
        self._file.flush()
        if self._tb is not None:
            step = int(_total(row["env_steps"]))
            for key, value in row.items():
                mean = _mean(value) if key != "chunk" else None
                if mean is not None:
                    self._tb.add_scalar(key, mean, step)

    def close(self) -> None:
        self._file.close()
        if self._tb is not None:
            self._tb.close()


def read_metrics(run_dir: str) -> list[dict]:
    """The rows of ``run_dir``'s metrics (plain or packed); FileNotFoundError if it has none."""
    path = metrics_file(run_dir)
    if path is None:
        raise FileNotFoundError(f"{run_dir!r}: no {METRICS_FILE} (not a train.py run directory)")
    with open_metrics(path) as f:
        return [json.loads(line) for line in f if line.strip()]


class Progress:
    """tqdm bar over episodes with env steps/s, ETA, recent mean return and success rate."""

    def __init__(self, total_episodes: int, initial: int = 0, enabled: bool = True):
        self.bar = tqdm(total=total_episodes, initial=initial, unit="ep", dynamic_ncols=True,
                        disable=not enabled, smoothing=0.1)

    def update(self, row: dict) -> None:
        episodes = int(_mean(row["episodes"]) or 0)
        self.bar.update(max(0, min(episodes, self.bar.total) - self.bar.n))
        fmt = lambda v, spec: "-" if v is None else format(v, spec)
        self.bar.set_postfix_str(
            f"steps/s {fmt(row['env_steps_per_sec'], '.0f')} "
            f"return {fmt(_mean(row['mean_episode_return']), '.1f')} "
            f"success {fmt(_mean(row['success_rate']), '.0%')}"
            + (f" greedy {fmt(_mean(row['greedy_success_rate']), '.0%')}" if "greedy_success_rate" in row
               else ""), refresh=False)

    def close(self) -> None:
        self.bar.close()


def summary(rows: Iterable[dict]) -> str:
    """One line about a run's first and last chunks, for the end of a CLI run."""
    rows = list(rows)
    if not rows:
        return "no chunks run"
    first, last = rows[0], rows[-1]
    fmt = lambda v: "n/a" if v is None else f"{v:.2f}"
    # With episodes longer than a chunk (the paper's 1,000 steps, 50-step chunks) the last chunk
    # often ends none: report the rates of the last chunk that did.
    ended = [r for r in rows if _mean(r["mean_episode_return"]) is not None]
    recent = ended[-1] if ended else last
    where = "last chunk" if recent is last else f"chunk {recent['chunk']}, the last with an episode ending"
    return (f"{_total(last['episodes'])} episodes, {_total(last['env_steps'])} env steps in "
            f"{last['wall_time']:.0f} s; mean episode return {fmt(_mean(first['mean_episode_return']))}"
            f" (first chunk) -> {fmt(_mean(recent['mean_episode_return']))} ({where}); success rate "
            f"{fmt(_mean(recent['success_rate']))} (all envs, exploration noise on); cumulative "
            f"average return {fmt(_mean(last['cumulative_average_return']))}")
