"""The learner's state as plain pytrees (NamedTuples of arrays).

Axis names used in shape comments:
  A  agents (2 for DMDDPG/MADDPG, 1 for DDPG)        C  critics of one kind (1, or 2 with twin critics)
  E  parallel envs                                   T  replay time slots (capacity per env)
  B  batch (sampled transitions)                     S  size of the global state (env.obs_size)
  O  padded per-agent observation size               D  per-agent action size (3, or 6 for DDPG)

Everything here is a pytree of arrays only, so the whole learner can be ``vmap``-ed over seeds,
sharded over a device mesh (env axis E of replay and env state), and saved by orbax as is.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import numpy as np

Params = Any  # a flax parameter pytree
PyTree = Any


class AgentLayout(NamedTuple):
    """How the global state S and the joint action split into agents (static, numpy).

    Per-agent observations of different sizes are zero-padded to a common size O so that all
    actors (and all local critics) run as one vmapped network with an explicit agent axis; a zero
    input feeds nothing through the first layer, so padding does not change what a network can learn.
    """

    obs_indices: np.ndarray   # int32[A, O]: indices into S of o_i (padding slots point at 0)
    obs_mask: np.ndarray      # float32[A, O]: 1 for real entries, 0 for padding
    action_indices: np.ndarray  # int32[A, D]: which of the env's action entries agent i drives

    @property
    def num_agents(self) -> int:
        return int(self.obs_indices.shape[0])

    @property
    def agent_obs_size(self) -> int:
        return int(self.obs_indices.shape[1])

    @property
    def agent_action_size(self) -> int:
        return int(self.action_indices.shape[1])


class NetState(NamedTuple):
    """Online and target parameters of one (possibly stacked) network plus its optimizer state."""

    params: Params          # leading axis A (actors, local critics) or C (global critics)
    target_params: Params   # same structure as params
    opt_state: Any          # optax state for params


class Transition(NamedTuple):
    """One env step of all envs (leading axis E when stored; B when sampled)."""

    obs: jax.Array            # float32[..., S]      S_t
    action: jax.Array         # float32[..., 6]      A_t = (a_1, a_2) as sent to the env
    reward: jax.Array         # float32[...]         R_g (global reward, Eq 30)
    local_rewards: jax.Array  # float32[..., A_env]  r_i (local rewards of the env's agents)
    next_obs: jax.Array       # float32[..., S]      the true S_{t+1} (before auto-reset)
    terminated: jax.Array     # float32[...]         1: no bootstrap from next_obs
    done: jax.Array           # float32[...]         1: the episode ended here (stops n-step sums)
    # float32[..., 6] the scripted expert's action at S_t: a teacher label for behaviour cloning.
    # None (an empty pytree node) when the run uses no expert, so unguided runs store, sample and
    # checkpoint exactly what they did before this field existed.
    expert_action: jax.Array | None = None


class ReplayState(NamedTuple):
    """Time-major ring buffer: slot t holds the transitions of all E envs of one vector step."""

    data: Transition   # every leaf [T, E, ...]
    insert_pos: jax.Array  # int32[] next slot to write
    size: jax.Array        # int32[] filled slots (≤ T)


class Batch(NamedTuple):
    """Sampled (possibly n-step) transitions, leading axis B."""

    obs: jax.Array            # float32[B, S]
    action: jax.Array         # float32[B, 6]
    reward: jax.Array         # float32[B] n-step discounted global reward
    local_rewards: jax.Array  # float32[B, A_env] n-step discounted local rewards
    next_obs: jax.Array       # float32[B, S] state to bootstrap from
    discount: jax.Array       # float32[B] γ^k · (1 − terminated): multiplies the target Q
    expert_action: jax.Array | None = None  # float32[B, 6] expert label at obs (None: no expert)


class Counters(NamedTuple):
    """Progress counters, carried on the device so a chunk never asks the host."""

    vector_steps: jax.Array   # int32[] env steps per env so far (total env steps = this · E)
    updates: jax.Array        # int32[] gradient updates so far
    chunks: jax.Array         # int32[] chunks run so far
    episodes: jax.Array       # int32[] finished episodes so far (over all envs)
    return_sum: jax.Array     # float32[] sum of the returns of all finished episodes


class LearnerState(NamedTuple):
    """Everything a run needs to continue exactly: what a checkpoint holds."""

    actor: NetState           # A stacked actors π_i
    global_critic: NetState   # C stacked centralized critics Q(S, A)
    local_critic: NetState    # C·A local critics Q_i(o_i, a_i) (axes [C, A]); empty ({}) without them
    replay: ReplayState
    env_state: PyTree         # the env's state, leading axis E
    noise_state: jax.Array    # float32[E, 6] Ornstein-Uhlenbeck state (zeros for Gaussian noise)
    key: jax.Array            # uint32[2] raw PRNG key (raw so orbax saves it as a plain array)
    counters: Counters
    # The slow average of the actor's params (TrainConfig.actor_average_rate), the actor that is
    # evaluated; None (an empty pytree node) without one, so such runs save what they always did.
    actor_average: Params | None = None
