"""Return-to-go, reward transforms, floors and clipping against plain per-episode loops."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from superb.core.returns import (
    average_reward_to_go,
    clip_labels,
    floor_value,
    return_to_go,
    transform_rewards,
)
from superb.data import Trajectories
from superb.errors import SuperbError
from tests.conftest import random_dataset


def naive_return_to_go(data: Trajectories, gamma: float, timeout_value: float) -> np.ndarray:
    """One episode at a time, one step at a time: G_t = r_t + gamma G_{t+1}."""
    out = []
    for episode in data.episodes():
        g = timeout_value if episode.timeouts[-1] else 0.0
        labels = []
        for r in episode.rewards[::-1]:
            g = float(r) + gamma * g
            labels.append(g)
        out.extend(labels[::-1])
    return np.array(out)


def test_hand_computed_terminal_and_timeout() -> None:
    data = Trajectories.from_arrays(
        observations=np.zeros((5, 1)),
        actions=np.zeros(5),
        rewards=np.array([1.0, 2.0, 3.0, 4.0, 5.0]),
        terminals=np.array([0, 0, 1, 0, 0]),
        timeouts=np.array([0, 0, 0, 0, 1]),
    )
    labels = return_to_go(data, 0.5, timeout_value=-10.0)
    # terminal episode: 3; 2 + 0.5*3; 1 + 0.5*3.5 -- timeout: 5 + 0.5*(-10); 4 + 0.5*0
    np.testing.assert_allclose(labels, [2.75, 3.5, 3.0, 4.0, 0.0])
    np.testing.assert_allclose(return_to_go(data, 1.0), [6.0, 5.0, 3.0, 9.0, 5.0])


def test_average_reward_to_go_worked_by_hand() -> None:
    """RvS-R's label: reward-to-go over the steps left in the longest episode (here 3)."""
    data = Trajectories.from_arrays(
        observations=np.zeros((5, 1)),
        actions=np.zeros(5),
        rewards=np.array([1.0, 0.0, 1.0, 0.0, 2.0]),
        terminals=np.array([0, 0, 1, 0, 0]),
        timeouts=np.array([0, 0, 0, 0, 1]),
    )
    np.testing.assert_allclose(average_reward_to_go(data), [2 / 3, 1 / 2, 1 / 1, 2 / 3, 2 / 2])
    np.testing.assert_allclose(
        average_reward_to_go(data, rewards=np.ones(5)), [3 / 3, 2 / 2, 1 / 1, 2 / 3, 1 / 2]
    )
    with pytest.raises(SuperbError, match="rewards have 4 steps"):
        average_reward_to_go(data, rewards=np.ones(4))


def test_floor_is_the_value_of_never_reaching_the_goal() -> None:
    gamma = 0.99
    floor = floor_value(gamma)
    assert floor == pytest.approx(-100.0)
    rng = np.random.default_rng(1)
    data = random_dataset(rng, [3, 50, 1], timeout_fraction=1.0)
    rewards = transform_rewards(np.zeros(data.num_steps), "antmaze")  # never at the goal
    labels = return_to_go(data, gamma, rewards=rewards, timeout_value=floor)
    np.testing.assert_allclose(labels, floor, rtol=1e-12)


@settings(max_examples=60, deadline=None)
@given(
    lengths=st.lists(st.integers(1, 12), min_size=1, max_size=12),
    gamma=st.floats(0.05, 1.0),
    timeout_value=st.floats(-50, 50),
    seed=st.integers(0, 2**31),
)
def test_matches_naive_loop(
    lengths: list[int], gamma: float, timeout_value: float, seed: int
) -> None:
    data = random_dataset(np.random.default_rng(seed), lengths)
    expected = naive_return_to_go(data, gamma, timeout_value)
    np.testing.assert_allclose(
        return_to_go(data, gamma, timeout_value=timeout_value), expected, rtol=1e-12, atol=1e-12
    )


def test_transforms_and_clipping() -> None:
    np.testing.assert_array_equal(transform_rewards(np.array([0, 1]), "antmaze"), [-1.0, 0.0])
    np.testing.assert_array_equal(transform_rewards(np.array([0, 1]), "identity"), [0.0, 1.0])
    with pytest.raises(SuperbError, match="unknown reward transform 'x'"):
        transform_rewards(np.zeros(2), "x")
    np.testing.assert_array_equal(
        clip_labels(np.array([-500.0, -3.0, 2.0]), -333.0, 0.0), [-333.0, -3.0, 0.0]
    )
    with pytest.raises(SuperbError, match="clip range is empty"):
        clip_labels(np.zeros(1), 1.0, 0.0)


def test_bad_gamma_and_rewards() -> None:
    data = random_dataset(np.random.default_rng(0), [2])
    for gamma in (0.0, 1.5, -0.1):
        with pytest.raises(SuperbError, match="gamma must be in"):
            return_to_go(data, gamma)
    with pytest.raises(SuperbError, match="rewards have 3 steps"):
        return_to_go(data, 0.9, rewards=np.zeros(3))
    with pytest.raises(SuperbError, match="timeout_value must be finite"):
        return_to_go(data, 1.0, timeout_value=floor_value(1.0))


def test_iql_locomotion_reward_scaling() -> None:
    """Two trajectories with returns 10 and 30: every reward x 1000 / (30 - 10) = x 50."""
    from superb.core.returns import scale_by_return_range

    rewards = np.array([4.0, 6.0, 10.0, 10.0, 10.0])
    scaled = scale_by_return_range(rewards, np.array([0, 2, 5]))
    np.testing.assert_allclose(scaled, rewards * 50.0)
    # equal returns: nothing to scale by
    same = np.array([4.0, 6.0, 7.0, 3.0])
    np.testing.assert_array_equal(scale_by_return_range(same, np.array([0, 2, 4])), same)


def test_associative_kernel_equals_the_numba_kernel() -> None:
    """The accelerator's kernel (a parallel associative scan) against the sequential one on
    random episodes, proposals (some -inf) and tails, gamma < 1 and = 1."""
    from superb.core.returns import backward_induction

    rng = np.random.default_rng(7)
    n = 5000
    is_last = rng.random(n) < 0.02
    is_last[-1] = True
    rewards = rng.normal(size=n)
    proposals = np.where(rng.random(n) < 0.3, -np.inf, rng.normal(0, 5, size=n))
    tails = rng.normal(size=n)
    for gamma in (0.99, 1.0):
        numba_labels = backward_induction(rewards, proposals, is_last, tails, gamma, kernel="numba")
        scan_labels = backward_induction(
            rewards, proposals, is_last, tails, gamma, kernel="associative"
        )
        np.testing.assert_allclose(scan_labels, numba_labels, rtol=1e-10, atol=1e-9)
    with pytest.raises(SuperbError, match="relabel kernel"):
        backward_induction(rewards, proposals, is_last, tails, 0.9, kernel="gpu")
