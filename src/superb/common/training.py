"""Running many jitted updates as one ``jax.lax.scan`` (one compiled program per chunk)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

__all__ = ["scan_updates"]


def scan_updates(
    update: Callable[[Any, Any], tuple[Any, Any]], state: Any, xs: Any
) -> tuple[Any, Any]:
    """Apply ``update(state, x) -> (state, info)`` for every ``x`` along ``xs``' leading axis;
    the final state and each ``info`` leaf averaged over the updates."""
    state, infos = jax.lax.scan(update, state, xs)
    return state, jax.tree.map(lambda leaf: jnp.mean(leaf, axis=0), infos)
