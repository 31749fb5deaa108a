"""The end-of-run summary line that train.py prints; the run's metrics record, plain or packed."""
from __future__ import annotations

import gzip
import json

import pytest

from mjx_assembly.train.logs import MetricsWriter, metrics_file, read_metrics, summary


def _row(chunk, ret, success, episodes):
    return {"chunk": chunk, "episodes": episodes, "env_steps": 100 * chunk, "wall_time": float(chunk),
            "mean_episode_return": ret, "success_rate": success, "cumulative_average_return": -1.0}


def test_summary_reports_the_last_chunk_in_which_an_episode_ended():
    # Episodes longer than a chunk: the last chunk ended none, its rates are null.
    rows = [_row(1, -100.0, 0.0, 5), _row(2, [-50.0, None], [0.5, None], 9), _row(3, None, None, 9)]
    line = summary(rows)
    assert "-100.00 (first chunk) -> -50.00 (chunk 2, the last with an episode ending)" in line
    assert "success rate 0.50" in line and line.startswith("9 episodes, 300 env steps in 3 s")
    assert "-> -50.00 (last chunk)" in summary(rows[:2])
    assert summary([]) == "no chunks run"


def test_packed_metrics_read_as_the_plain_file_and_a_resume_unpacks_them(tmp_path):
    """The shipped policies keep metrics.jsonl.gz only: it reads as the plain record, and a writer
    resuming there (train.py --resume) continues that record in metrics.jsonl, without the
    rows after its checkpoint and without leaving two records behind."""
    rows = [_row(c, -1.0 * c, 0.0, 2 * c) for c in (1, 2, 3)]
    with pytest.raises(FileNotFoundError, match="no metrics.jsonl"):
        read_metrics(str(tmp_path))
    with gzip.open(tmp_path / "metrics.jsonl.gz", "wt") as f:
        f.writelines(json.dumps(r) + "\n" for r in rows)
    assert metrics_file(str(tmp_path)) == str(tmp_path / "metrics.jsonl.gz")
    assert read_metrics(str(tmp_path)) == rows
    writer = MetricsWriter(str(tmp_path), tensorboard=False, resume_from_chunk=2)
    writer.write(_row(3, -9.0, 1.0, 7))
    writer.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["metrics.jsonl"]
    assert read_metrics(str(tmp_path)) == rows[:2] + [_row(3, -9.0, 1.0, 7)]
