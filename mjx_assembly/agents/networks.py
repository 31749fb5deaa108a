"""Actor and critic networks: three fully connected layers each (Sec 4.2.1).

Both are plain ``flax.linen`` modules with no state besides their parameters, so a stack of them
(one per agent, or twin critics) is made by ``jax.vmap`` over ``init``/``apply`` with parameters that
carry a leading axis; see ``algorithms.py``.
"""

from __future__ import annotations

from typing import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp


# Uniform ±1/sqrt(fan_in) for weights and biases (the DDPG paper's and PyTorch's default). Also
# cheap to compile: flax's default truncated normal costs seconds of XLA compile time on CPU per init.
_KERNEL_INIT = nn.initializers.variance_scaling(1.0 / 3.0, "fan_in", "uniform")


class MLP(nn.Module):
    """Dense layers with ReLU between them; ``features[-1]`` is the output width."""

    features: Sequence[int]
    layer_norm: bool = False

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        for i, width in enumerate(self.features):
            x = nn.Dense(width, kernel_init=_KERNEL_INIT, name=f"dense_{i}")(x)
            if i < len(self.features) - 1:
                if self.layer_norm:
                    x = nn.LayerNorm(name=f"norm_{i}")(x)
                x = nn.relu(x)
        return x


class Actor(nn.Module):
    """π_i(o_i) → a_i ∈ [-1, 1]^action_size (tanh output layer, Sec 4.2.1)."""

    action_size: int
    hidden_width: int = 256

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        return jnp.tanh(MLP((self.hidden_width, self.hidden_width, self.action_size))(obs))


class Critic(nn.Module):
    """Q(s, a) → scalar. The action is concatenated to the state at the input layer."""

    hidden_width: int = 256
    layer_norm: bool = False

    @nn.compact
    def __call__(self, obs: jax.Array, action: jax.Array) -> jax.Array:
        x = jnp.concatenate([obs, action], axis=-1)
        return MLP((self.hidden_width, self.hidden_width, 1), self.layer_norm)(x)[..., 0]


def actor_logits(params, obs: jax.Array) -> jax.Array:
    """The actor's output before its tanh, from ``Actor`` parameters (one agent's).

    A saturated tanh passes no gradient back, so a penalty on the action itself cannot pull a
    saturated actor back; one on these logits can. Computed from the parameter tree rather than a
    second module method, so the parameter names (and every shipped checkpoint) stay as they are.
    """
    layers = params["params"]["MLP_0"]
    x = obs
    for i in range(len(layers)):
        dense = layers[f"dense_{i}"]
        x = x @ dense["kernel"] + dense["bias"]
        if i < len(layers) - 1:
            x = jax.nn.relu(x)
    return x
