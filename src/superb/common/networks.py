"""The networks every learner builds on: ReLU MLPs (Flax), stacked ensembles (vmapped plain
JAX) and diagonal-Gaussian action heads.

* :func:`dense_stack` creates its ``Dense`` layers inside the calling Flax module, so a module
  built on it keeps the parameter names ``Dense_0, Dense_1, ...``; :class:`MLP` wraps it as a
  module of its own. The kernel initialiser is the caller's: Flax's LeCun normal for the RvS
  policy, orthogonal(sqrt 2) for IQL (:data:`ORTHOGONAL`), as their original code.
* :func:`init_stacked_mlp` / :func:`stacked_mlp` / :func:`ensemble_apply`: an ensemble of
  MLPs as stacked weight arrays (leading axis = member), every member's forward pass
  ``vmap``-ed; initialised as PyTorch's ``nn.Linear`` (the QRN of the paper's PyTorch code).
* :func:`gaussian_log_prob`, :func:`bounded_log_std` and :func:`sample_gaussian`: the
  Gaussian policy heads of RvS and IQL.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "LOG_2PI",
    "MLP",
    "ORTHOGONAL",
    "StackedParams",
    "bounded_log_std",
    "dense_stack",
    "ensemble_apply",
    "gaussian_log_prob",
    "init_stacked_mlp",
    "sample_gaussian",
    "stacked_mlp",
]

LOG_2PI = math.log(2.0 * math.pi)
ORTHOGONAL = nn.initializers.orthogonal(math.sqrt(2.0))
Initializer = Callable[..., jax.Array]
StackedParams = tuple[dict[str, jax.Array], ...]


# ---------------------------------------------------------------------------- Flax MLPs
def dense_stack(
    x: jax.Array,
    hidden: Sequence[int],
    out: int,
    kernel_init: Initializer = nn.linear.default_kernel_init,
    out_init: Initializer | None = None,
) -> jax.Array:
    """ReLU layers of widths ``hidden`` then a linear ``out`` layer, created in the calling
    module's compact scope (names ``Dense_0 .. Dense_len(hidden)``); the output layer's
    kernel from ``out_init`` when given, else ``kernel_init``."""
    for width in hidden:
        x = nn.relu(nn.Dense(width, kernel_init=kernel_init)(x))
    return nn.Dense(out, kernel_init=out_init or kernel_init)(x)


class MLP(nn.Module):
    """ReLU MLP ``hidden -> out`` (no activation on the output)."""

    hidden: tuple[int, ...]
    out: int
    kernel_init: Initializer = nn.linear.default_kernel_init
    out_init: Initializer | None = None  # the output layer's kernel; None: kernel_init

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        return dense_stack(x, self.hidden, self.out, self.kernel_init, self.out_init)


# ---------------------------------------------------------------------------- ensembles
def init_stacked_mlp(key: jax.Array, sizes: Sequence[int], members: int) -> StackedParams:
    """Fresh parameters of ``members`` MLPs with layer sizes ``sizes`` (input first), PyTorch
    ``nn.Linear`` style: weights and biases uniform in ``+-1/sqrt(fan_in)``, independently
    per member; ``params[l]["w"]`` is ``(members, in, out)``, ``params[l]["b"]``
    ``(members, out)``."""
    keys = jax.random.split(key, 2 * (len(sizes) - 1))
    params = []
    for layer, (fan_in, fan_out) in enumerate(itertools.pairwise(sizes)):
        bound = 1.0 / math.sqrt(fan_in)
        w = jax.random.uniform(
            keys[2 * layer], (members, fan_in, fan_out), jnp.float32, -bound, bound
        )
        b = jax.random.uniform(keys[2 * layer + 1], (members, fan_out), jnp.float32, -bound, bound)
        params.append({"w": w, "b": b})
    return tuple(params)


def stacked_mlp(params: StackedParams, x: jax.Array) -> jax.Array:
    """One member's forward pass (ReLU between layers, linear output)."""
    for layer in params[:-1]:
        x = jax.nn.relu(x @ layer["w"] + layer["b"])
    return x @ params[-1]["w"] + params[-1]["b"]


def ensemble_apply(params: StackedParams, x: jax.Array) -> jax.Array:
    """Every member on the same inputs: ``(B, in) -> (members, B, out)``."""
    return jax.vmap(stacked_mlp, in_axes=(0, None))(params, x)


def stacked_shapes(sizes: Sequence[int], members: int) -> list[tuple[tuple[int, ...], ...]]:
    """``[(w shape, b shape), ...]`` of :func:`init_stacked_mlp` (for checkpoint checks)."""
    return [((members, i, o), (members, o)) for i, o in itertools.pairwise(sizes)]


# ---------------------------------------------------------------------------- Gaussian heads
def gaussian_log_prob(mean: jax.Array, log_std: jax.Array, actions: jax.Array) -> jax.Array:
    """Log-density of a diagonal Gaussian, summed over the last (action) axis."""
    z = (actions - mean) * jnp.exp(-log_std)
    return -jnp.sum(0.5 * jnp.square(z) + log_std + 0.5 * LOG_2PI, axis=-1)


def bounded_log_std(raw: jax.Array, low: float, high: float) -> jax.Array:
    """Soft clamp to [low, high] with softplus: about the identity inside, smooth at the
    bounds (never a zero gradient inside them)."""
    upper = high - jax.nn.softplus(high - raw)
    return low + jax.nn.softplus(upper - low)


def sample_gaussian(
    mean: Any, std: Any, rng: np.random.Generator, bound: float | None
) -> np.ndarray:
    """``mean + std * N(0, 1)`` drawn from ``rng`` (float64), clipped to ``[-bound, bound]``
    unless ``bound`` is None; float32 actions."""
    mean, std = np.asarray(mean, np.float64), np.asarray(std, np.float64)
    actions = mean + std * rng.standard_normal(mean.shape)
    if bound is not None:
        actions = np.clip(actions, -bound, bound)
    return actions.astype(np.float32)
