"""Tests for evaluation target returns (superb.core.targets), against hand computations."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest

from superb.core.qrn import QRNConfig, QRNModel
from superb.core.targets import dynamic_targets, initial_static_targets, static_target_update
from superb.errors import SuperbError


def _constant_model() -> QRNModel:
    """Two members whose quantiles do not depend on the state (zero weights, no hidden layer).

    Member A outputs (crossed) 4, 1, 3, 2 ; member B outputs 0, 5, 6, -1; de-normalised by
    std 2 and mean 1: A -> 9, 3, 7, 5 ; B -> 1, 11, 13, -1.
    """
    config = QRNConfig(members=2, hidden=(), num_quantiles=4)
    return QRNModel(
        params=(
            {
                "w": jnp.zeros((2, 3, 4)),
                "b": jnp.array([[4.0, 1.0, 3.0, 2.0], [0.0, 5.0, 6.0, -1.0]]),
            },
        ),
        obs_mean=np.zeros(3),
        obs_std=np.ones(3),
        target_mean=np.asarray(1.0),
        target_std=np.asarray(2.0),
        config=config,
    )


def test_dynamic_target_is_top_quantile_estimate_plus_delta() -> None:
    obs = np.random.default_rng(0).normal(size=(5, 3))
    model = _constant_model()
    # sorted A: 3 5 7 9 ; sorted B: -1 1 11 13
    mean_top2 = ((7 + 11) / 2 + (9 + 13) / 2) / 2  # 10
    min_top2 = (7 + 9) / 2  # 8
    got = dynamic_targets(model, obs, delta=0.5, top_k=2)
    assert got.dtype == np.float64 and got.shape == (5,)
    np.testing.assert_allclose(got, mean_top2 + 0.5, rtol=1e-6)
    got = dynamic_targets(model, obs, delta=-1.0, aggregate="min", top_k=2)
    np.testing.assert_allclose(got, min_top2 - 1.0, rtol=1e-6)
    np.testing.assert_allclose(dynamic_targets(model, obs, top_k=1), (9 + 13) / 2, rtol=1e-6)


def test_dynamic_target_rejects_bad_delta() -> None:
    with pytest.raises(SuperbError, match="delta"):
        dynamic_targets(_constant_model(), np.zeros((1, 3)), delta=math.nan)


def test_static_update_hand_example() -> None:
    got = static_target_update(np.array([10.0, 5.0]), np.array([1.0, -1.0]), 0.5)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, [18.0, 12.0])
    np.testing.assert_array_equal(
        static_target_update(np.array([10.0]), np.array([3.0]), 1.0), [7.0]
    )


def test_static_target_after_a_trajectory_matches_formula() -> None:
    rng = np.random.default_rng(1)
    gamma, steps, episodes = 0.97, 40, 6
    rewards = rng.normal(size=(steps, episodes))
    g0 = 25.0
    targets = initial_static_targets(g0, episodes)
    for t in range(steps):
        targets = static_target_update(targets, rewards[t], gamma)
    for e in range(episodes):
        collected = sum(gamma**t * rewards[t, e] for t in range(steps))
        assert targets[e] == pytest.approx((g0 - collected) / gamma**steps, rel=1e-10)


def test_static_target_for_antmaze_style_rewards() -> None:
    """r - 1 rewards (-1 per step), gamma 0.997, start at the floor's complement: a target
    of -k steps' worth of discounted -1s reaches exactly 0 after k steps."""
    gamma, k = 0.997, 25
    g = initial_static_targets(-(1 - gamma**k) / (1 - gamma), 1)
    for _ in range(k):
        g = static_target_update(g, np.array([-1.0]), gamma)
    assert g[0] == pytest.approx(0.0, abs=1e-9)


def test_initial_static_targets() -> None:
    got = initial_static_targets(3, 4)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, [3.0, 3.0, 3.0, 3.0])
    assert initial_static_targets(1.0, 0).shape == (0,)


@pytest.mark.parametrize("gamma", [0.0, -0.5, 1.5, math.nan])
def test_static_update_rejects_bad_gamma(gamma: float) -> None:
    with pytest.raises(SuperbError, match="gamma"):
        static_target_update(np.zeros(2), np.zeros(2), gamma)


def test_static_update_rejects_mismatched_shapes() -> None:
    with pytest.raises(SuperbError, match="shape"):
        static_target_update(np.zeros(2), np.zeros(3), 0.9)


def test_initial_static_targets_rejects_bad_arguments() -> None:
    with pytest.raises(SuperbError):
        initial_static_targets(math.inf, 2)
    with pytest.raises(SuperbError):
        initial_static_targets(1.0, -1)


def test_constant_target_never_moves() -> None:
    """RvS-R's rule: the start value at every step, whatever the rewards."""
    from superb.core.targets import TargetRule

    rule = TargetRule("constant", value=0.25)
    first = rule.initial(np.zeros((3, 2)))
    np.testing.assert_array_equal(first, [0.25, 0.25, 0.25])
    later = rule.update(first, np.zeros((3, 2)), np.array([1.0, -1.0, 5.0]))
    np.testing.assert_array_equal(later, first)
