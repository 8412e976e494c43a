"""Shared test helpers: small random datasets and plain-Python oracles."""

from __future__ import annotations

import numpy as np
import pytest

from superb.data import Trajectories


def random_dataset(
    rng: np.random.Generator,
    lengths: list[int],
    *,
    obs_dim: int = 3,
    timeout_fraction: float = 0.5,
    with_next_observations: bool = False,
) -> Trajectories:
    """Episodes of the given lengths; each ends in a terminal or (randomly) a timeout."""
    n = sum(lengths)
    ends = np.cumsum(lengths) - 1
    is_timeout = rng.random(len(lengths)) < timeout_fraction
    terminals = np.zeros(n, dtype=bool)
    timeouts = np.zeros(n, dtype=bool)
    terminals[ends[~is_timeout]] = True
    timeouts[ends[is_timeout]] = True
    observations = rng.normal(size=(n, obs_dim)).astype(np.float32)
    return Trajectories.from_arrays(
        observations=observations,
        actions=rng.uniform(-1, 1, size=(n, 2)).astype(np.float32),
        rewards=rng.normal(size=n),
        terminals=terminals,
        timeouts=timeouts,
        next_observations=rng.normal(size=(n, obs_dim)).astype(np.float32)
        if with_next_observations
        else None,
    )


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(0)
