"""The relabel kernel against the paper's own per-trajectory loop (Appendix B.1)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from superb.core.augment import paper_relabel_loop, relabel
from superb.core.returns import return_to_go
from superb.data import Trajectories
from superb.errors import SuperbError
from tests.conftest import random_dataset


def per_trajectory_paper_labels(
    data: Trajectories, suffix_proposals: np.ndarray, gamma: float
) -> np.ndarray:
    """Run Appendix B.1's loop on every trajectory. ``suffix_proposals[i]``: V at obs ``i``."""
    out: list[float] = []
    for lo, hi in zip(data.episode_starts[:-1], data.episode_starts[1:], strict=True):
        out.extend(paper_relabel_loop(data.rewards[lo:hi], suffix_proposals[lo:hi], gamma))
    return np.array(out)


def bootstrap_reference(
    data: Trajectories,
    suffix_proposals: np.ndarray,
    successor_proposals: np.ndarray,
    gamma: float,
    floor: float,
) -> np.ndarray:
    """The bootstrap rule written out per trajectory, step by step."""
    out: list[float] = []
    for lo, hi in zip(data.episode_starts[:-1], data.episode_starts[1:], strict=True):
        labels = []
        last = hi - 1
        ret = data.rewards[last] + (
            gamma * max(floor, successor_proposals[last]) if data.timeouts[last] else 0.0
        )
        labels.append(ret)
        for i in range(last - 1, lo - 1, -1):
            ret = max(
                data.rewards[i] + gamma * ret, data.rewards[i] + gamma * suffix_proposals[i + 1]
            )
            labels.append(ret)
        out.extend(labels[::-1])
    return np.array(out)


def _next_proposals(data: Trajectories, suffix: np.ndarray, after_last: np.ndarray) -> np.ndarray:
    """The kernel's layout: entry i is the proposal of the state step i leads to."""
    nxt = np.empty(data.num_steps)
    nxt[:-1] = suffix[1:]
    nxt[data.is_last] = after_last[data.is_last]
    return nxt


episode_lengths = st.lists(st.integers(1, 15), min_size=1, max_size=10)


@settings(max_examples=80, deadline=None)
@given(lengths=episode_lengths, gamma=st.floats(0.1, 1.0), seed=st.integers(0, 2**31))
def test_paper_rule_equals_paper_loop(lengths: list[int], gamma: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    data = random_dataset(rng, lengths)
    suffix = rng.normal(scale=3.0, size=data.num_steps)
    after_last = rng.normal(scale=3.0, size=data.num_steps)
    labels = relabel(data, _next_proposals(data, suffix, after_last), gamma, rule="paper")
    expected = per_trajectory_paper_labels(data, suffix, gamma)
    np.testing.assert_array_equal(labels, expected)  # bit for bit


@settings(max_examples=80, deadline=None)
@given(
    lengths=episode_lengths,
    gamma=st.floats(0.1, 1.0),
    floor=st.floats(-5.0, 5.0),
    seed=st.integers(0, 2**31),
)
def test_bootstrap_rule_equals_reference(
    lengths: list[int], gamma: float, floor: float, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    data = random_dataset(rng, lengths)
    suffix = rng.normal(scale=3.0, size=data.num_steps)
    after_last = rng.normal(scale=3.0, size=data.num_steps)
    nxt = _next_proposals(data, suffix, after_last)
    labels = relabel(data, nxt, gamma, rule="bootstrap", floor=floor)
    np.testing.assert_allclose(
        labels, bootstrap_reference(data, suffix, after_last, gamma, floor), rtol=1e-12, atol=1e-12
    )


@settings(max_examples=40, deadline=None)
@given(lengths=episode_lengths, gamma=st.floats(0.1, 1.0), seed=st.integers(0, 2**31))
def test_labels_never_below_monte_carlo(lengths: list[int], gamma: float, seed: int) -> None:
    """The max in the backward induction: augmented labels dominate the data's own returns."""
    rng = np.random.default_rng(seed)
    data = random_dataset(rng, lengths)
    nxt = rng.normal(size=data.num_steps)
    mc = return_to_go(data, gamma)
    assert (relabel(data, nxt, gamma, rule="paper") >= mc - 1e-12).all()
    floor = -10.0
    mc_floor = return_to_go(data, gamma, timeout_value=floor)
    assert (relabel(data, nxt, gamma, rule="bootstrap", floor=floor) >= mc_floor - 1e-12).all()


def test_hand_computed_example() -> None:
    # One timed-out episode of 3 steps, rewards -1, gamma 0.5, floor -2.
    data = Trajectories.from_arrays(
        observations=np.zeros((3, 1)),
        actions=np.zeros(3),
        rewards=-np.ones(3),
        timeouts=np.array([0, 0, 1]),
    )
    nxt = np.array([-4.0, 0.0, -10.0])  # proposals of s1, s2, s3 (after the timeout)
    # bootstrap: l2 = -1 + .5*max(-2, -10) = -2; l1 = -1 + .5*max(-2, 0) = -1;
    #            l0 = -1 + .5*max(-1, -4) = -1.5
    np.testing.assert_allclose(relabel(data, nxt, 0.5, floor=-2.0), [-1.5, -1.0, -2.0])
    # paper: l2 = -1; l1 = -1 + .5*max(-1, 0) = -1; l0 = -1 + .5*max(-1, -4) = -1.5
    np.testing.assert_allclose(relabel(data, nxt, 0.5, rule="paper"), [-1.5, -1.0, -1.0])
    # -inf proposals: plain Monte-Carlo (bootstrap rule with floor as the timeout value)
    no = np.full(3, -np.inf)
    np.testing.assert_allclose(
        relabel(data, no, 0.5, floor=-2.0), return_to_go(data, 0.5, timeout_value=-2.0)
    )


def test_length_one_episodes() -> None:
    data = random_dataset(np.random.default_rng(3), [1, 1, 1], timeout_fraction=0.0)
    labels = relabel(data, np.full(3, 100.0), 0.9, rule="bootstrap", floor=0.0)
    np.testing.assert_array_equal(labels, data.rewards)  # terminal: nothing follows


def test_rejects_bad_inputs() -> None:
    data = random_dataset(np.random.default_rng(0), [3])
    with pytest.raises(SuperbError, match="next_proposals must have shape"):
        relabel(data, np.zeros(2), 0.9)
    with pytest.raises(SuperbError, match="NaN"):
        relabel(data, np.array([0.0, np.nan, 0.0]), 0.9)
    with pytest.raises(SuperbError, match="unknown end-of-episode rule 'x'"):
        relabel(data, np.zeros(3), 0.9, rule="x")
