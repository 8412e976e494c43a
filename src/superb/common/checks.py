"""Type predicates shared by the config validators (bools are not numbers here), and the
input check of the learners' training arrays."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from superb.errors import SuperbError


def is_int(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def is_real(value: Any) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


def is_finite_real(value: Any) -> bool:
    return is_real(value) and math.isfinite(value)


def finite_float_array(name: str, array: Any, ndim: int) -> np.ndarray:
    """``array`` as float64 when it holds finite real numbers of rank ``ndim``; a one-line
    :class:`SuperbError` naming it otherwise."""
    array = np.asarray(array)
    if not (np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)):
        raise SuperbError(f"{name} must hold numbers, got dtype {array.dtype}")
    if array.ndim != ndim:
        raise SuperbError(f"{name} must have rank {ndim}, got shape {array.shape}")
    if not np.isfinite(array).all():
        raise SuperbError(f"{name} contains NaN or infinite values")
    return array.astype(np.float64, copy=False)


def observation_batch(observations: Any, obs_dim: int) -> tuple[np.ndarray, bool]:
    """A batch ``(B, obs_dim)`` or one state ``(obs_dim,)`` as float32 ``(B, obs_dim)``, and
    whether it was one state; a one-line :class:`SuperbError` for any other shape."""
    obs = np.asarray(observations, dtype=np.float32)
    single = obs.ndim == 1
    if single:
        obs = obs[None]
    if obs.ndim != 2 or obs.shape[1] != obs_dim:
        raise SuperbError(
            f"observations must have shape (batch, {obs_dim}), got {np.shape(observations)}"
        )
    return obs, single
