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


def test_corl_targets_replace_the_dt_columns_rule_alone() -> None:
    """``targets.dt_rule=corl``: the dt column starts at CORL's target return of the
    dataset's env (its configs: hopper 3600, halfcheetah 12000, walker2d 5000) and subtracts
    each reward; DT-SB(n) and RvS keep the configured rule (here static from the labels)."""
    from superb.core.augment import label_setup
    from superb.pipeline.columns import Column
    from superb.pipeline.config import TargetConfig
    from superb.pipeline.stages import column_targets
    from tests.conftest import random_dataset

    data = random_dataset(np.random.default_rng(0), [5, 7])
    setup = label_setup(data, gamma=1.0, end_rule="paper")
    labels = np.array([2.0, 9.0, 4.0])
    config = TargetConfig(rule="static", dt_rule="corl")
    observations = np.zeros((2, 3))
    for dataset, corl in (
        ("hopper-medium-replay", 3600.0),
        ("/data/halfcheetah-medium-replay-v2.hdf5", 12000.0),
        ("walker2d-medium", 5000.0),
    ):
        rule = column_targets(config, Column.parse("dt"), setup, None, labels, dataset)
        start = rule.initial(observations)
        np.testing.assert_array_equal(start, [corl, corl])
        after = rule.update(start, observations, np.array([1.5, -2.0]))
        np.testing.assert_array_equal(after, [corl - 1.5, corl + 2.0])
        for other in ("dt-sb1", "rvs"):
            rule = column_targets(config, Column.parse(other), setup, None, labels, dataset)
            np.testing.assert_array_equal(rule.initial(observations), [9.0, 9.0])
    column = TargetConfig(rule="static")  # the default dt_rule: the column's rule, as RvS
    rule = column_targets(column, Column.parse("dt"), setup, None, labels, "hopper-medium")
    np.testing.assert_array_equal(rule.initial(observations), [9.0, 9.0])


def test_corl_targets_are_checked_only_for_a_run_with_a_dt_column() -> None:
    from superb.core.augment import label_setup
    from superb.pipeline.checks import check_dt_targets
    from superb.pipeline.columns import Column
    from superb.pipeline.config import TargetConfig
    from tests.conftest import random_dataset

    data = random_dataset(np.random.default_rng(0), [5, 7])
    discounted = label_setup(data, gamma=0.99)
    corl = TargetConfig(dt_rule="corl")
    rvs = [Column.parse("rvs"), Column.parse("dt-sb1")]
    check_dt_targets(corl, rvs, "pointmaze-medium-stitch", discounted)  # no dt column
    check_dt_targets(
        corl, [Column.parse("dt")], "hopper-medium", label_setup(data, gamma=1.0, end_rule="paper")
    )
    with pytest.raises(SuperbError, match="pointmaze-medium-stitch is none of them"):
        check_dt_targets(corl, [Column.parse("dt")], "pointmaze-medium-stitch", discounted)
    with pytest.raises(SuperbError, match=r"labels have gamma 0\.99 and reward transform"):
        check_dt_targets(corl, [Column.parse("dt")], "hopper-medium", discounted)


def test_label_cap_keeps_targets_at_most_the_largest_label() -> None:
    """``targets.label_cap``: the constant model's dynamic target (mean of the top 2, 10, plus
    delta 3: 13) is held at the largest label 11.5; a cap above it changes nothing; the
    static rule starts at that largest label plus delta, held there too, then decrements."""
    from dataclasses import replace

    from superb.core.augment import label_setup
    from superb.pipeline.config import TargetConfig
    from superb.pipeline.stages import target_rule
    from tests.conftest import random_dataset

    setup = label_setup(
        random_dataset(np.random.default_rng(0), [5, 7]), gamma=1.0, end_rule="paper"
    )
    obs = np.zeros((2, 3))
    config = TargetConfig(delta=3.0, top_k=2, label_cap=True)
    rule = target_rule(config, setup, _constant_model(), np.array([2.0, 11.5, 4.0]))
    np.testing.assert_allclose(rule.initial(obs), [11.5, 11.5])
    rule = target_rule(config, setup, _constant_model(), np.array([2.0, 20.0]))
    np.testing.assert_allclose(rule.initial(obs), [13.0, 13.0], rtol=1e-6)
    uncapped = target_rule(replace(config, label_cap=False), setup, _constant_model(), None)
    np.testing.assert_allclose(uncapped.initial(obs), [13.0, 13.0], rtol=1e-6)
    static = target_rule(config, setup, None, np.array([2.0, 11.5]), static=True)
    start = static.initial(obs)
    np.testing.assert_array_equal(start, [11.5, 11.5])
    np.testing.assert_array_equal(static.update(start, obs, np.array([1.0, -1.0])), [10.5, 11.5])
