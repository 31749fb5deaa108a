"""The one display name of each algorithm, for every table, plot legend and log line.

The paper names its method DMDDPG in the text and figures, but its Tables 4 and 6 print it as
"DE-MADDPG"; this repo says DMDDPG everywhere and gives the paper's table name once, beside the
paper's numbers (README).
"""

from __future__ import annotations

ALGO_DISPLAY = {"dmddpg": "DMDDPG", "maddpg": "MADDPG", "ddpg": "DDPG"}
"""``TrainConfig.algo`` → display name."""

POLICY_DISPLAY = {**ALGO_DISPLAY, "expert": "Expert"}
"""Display names of everything eval.py evaluates: the algorithms and the scripted expert."""

PAPER_TABLE_NAMES = {"dmddpg": "DE-MADDPG"}
"""Where the paper's tables name an algorithm otherwise."""


def display_name(algo: str) -> str:
    """The display name of ``algo`` (an unknown one as given)."""
    return POLICY_DISPLAY.get(algo, algo)
