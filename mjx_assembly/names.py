"""The names the package's parts share: outcomes, reward terms, and the display name of each
algorithm and hole, for every table, plot legend and log line.

Defined here once and read everywhere else, so that a table, a plot and a log agree. This module
imports nothing of the package.

The paper names its method DMDDPG in the text and figures, but its Tables 4 and 6 print it as
"DE-MADDPG"; this repo says DMDDPG everywhere and gives the paper's table name once, beside the
paper's numbers (README).
"""

from __future__ import annotations

# --- how an episode (an evaluation trial) ends ----------------------------------------------------

OUTCOMES = ("success", "collision", "out_of_workspace", "timeout", "nan", "nan_action")
"""How a trial ends; exactly one per trial. 'timeout' = step limit reached (env truncation or the
rollout's own limit) without success or failure. 'nan_action' = the policy gave a non-finite action
at some step of a trial that did not succeed: the env zeroes such actions, so the trial would
otherwise show as a timeout (or whatever the frozen arm ran into)."""

FAILURE_REASONS = OUTCOMES[1:]
"""The outcomes that are failures."""

# --- rewards (Eq 21-30) -----------------------------------------------------------------------------

REWARD_TERMS = ("R_g", "R_F", "R_workspace", "R_theta", "R_1", "R_2", "shaping")
"""The terms that add up to the global reward (Eq 30, per step), in logging order; each is logged
as ``reward/<term>``."""

REWARD_PARTS = ("r_L", "r_z", "r_in", "in_virtual_space")
"""Parts of R_1 logged for diagnosis as ``reward_part/<part>`` (not summed again)."""

# --- what the learner logs (metrics.jsonl, one row per chunk) -------------------------------------

CRITIC_GLOBAL_KEY = "loss/critic_global"
CRITIC_LOCAL_KEY = "loss/critic_local"
ACTOR_KEY = "loss/actor"
Q_MEAN_KEY = "q/mean"
LOSS_KEYS = (CRITIC_GLOBAL_KEY, CRITIC_LOCAL_KEY, ACTOR_KEY, Q_MEAN_KEY)
"""What every update reports: the critics' TD losses, the total actor loss, the mean Q of the
batch (averaged over a chunk's updates; null before the first update)."""

BC_KEYS = ("loss/bc", "bc/weight", "bc/q_filter_kept")
"""What an update with behaviour cloning (``bc_weight > 0``) reports besides: the cloning loss,
its weight and the share of labels the Q-filter kept."""

ACTION_PENALTY_KEY = "loss/action_penalty"
SATURATION_PENALTY_KEY = "loss/saturation_penalty"

EPISODE_ENDS = ("success", "collision", "out_of_workspace", "nan")
"""The end flags of an env episode (``State.metrics``; 'nan': the physics blew up), each logged
per chunk as ``<end>_rate``. An episode that ends with none of them was truncated."""

CHUNK_KEYS = ("chunk", "episodes", "env_steps", "wall_time", "env_steps_per_sec",
              "mean_episode_return", "cumulative_average_return", "success_rate", "collision_rate",
              "out_of_workspace_rate", "episode_length", *LOSS_KEYS)
"""Keys present in every row of metrics.jsonl (besides ``reward/<term>`` and the optional
groups: ``learner_*``, ``greedy_*``, ``curriculum_*``)."""

# --- display names ----------------------------------------------------------------------------------

ALGO_DISPLAY = {"dmddpg": "DMDDPG", "maddpg": "MADDPG", "ddpg": "DDPG"}
"""``algo`` → display name."""

POLICY_DISPLAY = {**ALGO_DISPLAY, "expert": "Expert", "search": "Expert + F/T search"}
"""Display names of everything eval.py evaluates: the algorithms, the scripted expert and the
expert with its force-guided search (``env.search``)."""

PAPER_TABLE_NAMES = {"dmddpg": "DE-MADDPG"}
"""Where the paper's tables name an algorithm otherwise."""

TABLE_TASK_TITLES = {"round": "Circular shaft-hole assembly", "square": "Square shaft-hole assembly"}
"""Column-group titles of Table 4 (circular first, as in the paper)."""

PLOT_TASK_TITLES = {"round": "Circular shaft-hole", "square": "Square shaft-hole", None: "Assembly"}
"""Panel titles of the training-curve figures (None: a run whose config names no task)."""


def display_name(algo: str) -> str:
    """The display name of ``algo`` (an unknown one as given)."""
    return POLICY_DISPLAY.get(algo, algo)
