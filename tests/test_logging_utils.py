"""The end-of-run summary line that train.py prints."""
from __future__ import annotations

from mjx_assembly.train.logs import summary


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
