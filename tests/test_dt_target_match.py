"""experiments/dt_target_match.py: the best episodes' opening windows it feeds a DT."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from superb.errors import SuperbError
from tests.conftest import load_script

ROOT = Path(__file__).resolve().parents[1]


def _script(monkeypatch: pytest.MonkeyPatch) -> Any:
    monkeypatch.syspath_prepend(str(ROOT / "experiments"))  # it imports dt_target_modes
    return load_script(ROOT / "experiments" / "dt_target_match.py")


def test_best_episode_windows_picks_the_highest_returns_long_enough(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    match = _script(monkeypatch)
    lengths = [3, 5, 4, 6]  # the 3-step episode has the highest return but is too short
    rewards = np.concatenate(
        [np.full(3, 10.0), np.arange(1.0, 6.0), np.full(4, 0.5), np.full(6, 2.0)]
    )
    starts = np.array([0, 3, 8, 12, 18])  # with the end, as Trajectories.episode_starts
    observations = np.arange(18, dtype=np.float32)[:, None] * np.ones((1, 2), np.float32)
    actions = -observations[:, :1]
    assert sum(lengths) == len(rewards) == len(observations)

    states, acts, so_far, returns = match.best_episode_windows(
        observations, actions, rewards, starts, best=2, length=4
    )

    # returns: 30 (too short), 15 (steps 3-7), 2 (steps 8-11), 12 (steps 12-17)
    np.testing.assert_array_equal(returns, [15.0, 12.0])
    np.testing.assert_array_equal(states[:, :, 0], [[3, 4, 5, 6], [12, 13, 14, 15]])
    np.testing.assert_array_equal(acts[:, :, 0], -states[:, :, 0])
    # reward received before each step: episode 1 earns 1, 2, 3, ...; episode 3 earns 2 a step
    np.testing.assert_array_equal(so_far, [[0, 1, 3, 6], [0, 2, 4, 6]])


def test_best_episode_windows_refuses_data_without_a_long_enough_episode(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    match = _script(monkeypatch)
    rewards = np.ones(7)
    observations = np.zeros((7, 2), np.float32)
    with pytest.raises(SuperbError, match="20 steps of context"):
        match.best_episode_windows(
            observations, observations[:, :1], rewards, np.array([0, 3, 7]), best=2, length=20
        )
