"""Tests of the RvS / BC / %BC policy against known data-generating rules.

Every dataset here is drawn from a rule we know in closed form, and the trained policy is
compared with that rule on held-out points, never with its own earlier output. Sizes are tiny
(2 x 64 hidden, 4000 samples, at most 20 epochs) so the file runs in seconds on 2 cores.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from superb.agents.rvs import (
    PolicyConfig,
    PolicyModel,
    act,
    load_policy,
    log_prob,
    policy_std,
    read_policy_metadata,
    sample_actions,
    save_policy,
    top_fraction_mask,
    train_policy,
)
from superb.common.checkpoint import load_checkpoint, save_checkpoint
from superb.errors import DataError, SuperbError

N = 4000
OBS_DIM = 3
NOISE = 0.05
# Return labels on an AntMaze-like raw scale; u in [-1, 1] is the return rescaled.
G_LOW, G_HIGH = -200.0, -100.0
TINY = PolicyConfig(hidden=(64, 64), batch_size=64, epochs=20, learning_rate=3e-3)


def _u(g: np.ndarray) -> np.ndarray:
    return (np.asarray(g) - (G_LOW + G_HIGH) / 2) / ((G_HIGH - G_LOW) / 2)


def rule(s: np.ndarray, g: np.ndarray) -> np.ndarray:
    """The known policy: a0 linear in (state, return), a1 a smooth sign of the return."""
    u = _u(g)
    return np.stack([0.5 * s[:, 0] + 0.4 * u, 0.7 * np.tanh(4.0 * u)], axis=1)


def make_data(seed: int, n: int = N) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    s = rng.uniform(-1, 1, (n, OBS_DIM))
    g = rng.uniform(G_LOW, G_HIGH, n)  # independent of the state
    a = rule(s, g) + rng.normal(0, NOISE, (n, 2))
    return s, a, g


@pytest.fixture(scope="module")
def data():
    return make_data(0)


@pytest.fixture(scope="module")
def held_out():
    s, _, g = make_data(1, 1000)
    return s, g


@pytest.fixture(scope="module")
def rvs_model(data):
    s, a, g = data
    return train_policy(s, a, g, TINY, seed=0)


@pytest.fixture(scope="module")
def bc_model(data):
    s, a, g = data
    return train_policy(s, a, g, dataclasses.replace(TINY, conditioned=False), seed=0)


# ---------------------------------------------------------------- acceptance: p(a | s, g)


@pytest.mark.parametrize("loss", ["gaussian", "mse"])
def test_conditioned_policy_recovers_known_rule(data, held_out, rvs_model, loss):
    s, a, g = data
    model = (
        rvs_model
        if loss == "gaussian"
        else train_policy(s, a, g, dataclasses.replace(TINY, loss="mse"), seed=0)
    )
    hs, hg = held_out
    error = np.abs(act(model, hs, hg) - rule(hs, hg))
    # A policy that ignored g would be off by ~0.2 (a0) and ~0.55 (a1) on average.
    assert error.mean(axis=0).max() < 0.05, error.mean(axis=0)
    assert np.quantile(error, 0.99, axis=0).max() < 0.2


def test_changing_target_changes_action_as_data_says(rvs_model, held_out):
    hs, _ = held_out
    s = hs[:200]
    high, low = -110.0, -190.0  # u = +0.8 and -0.8
    a_high, a_low = act(rvs_model, s, high), act(rvs_model, s, low)
    # a0 = 0.5 s0 + 0.4 u: raising the return by 1.6 in u raises a0 by 0.64 for every state
    np.testing.assert_allclose(a_high[:, 0] - a_low[:, 0], 0.64, atol=0.1)
    # a1 = 0.7 tanh(4u): the sign follows the return, magnitude about 0.70
    assert (a_high[:, 1] > 0).all() and (a_low[:, 1] < 0).all()
    np.testing.assert_allclose(a_high[:, 1], 0.7 * np.tanh(3.2), atol=0.1)
    np.testing.assert_allclose(a_low[:, 1], -0.7 * np.tanh(3.2), atol=0.1)


def test_inputs_on_any_scale_are_normalised(data, held_out):
    # the same rule on states at 1000 +- 100: a network fed raw inputs would not learn it
    s, a, g = data
    model = train_policy(1000 + 100 * s, a, g, TINY, seed=0)
    hs, hg = held_out
    error = np.abs(act(model, 1000 + 100 * hs, hg) - rule(hs, hg))
    assert error.mean(axis=0).max() < 0.05, error.mean(axis=0)


def test_raw_inputs_when_normalisation_is_off(data, held_out):
    """RvS-R's setting: no statistics are applied (zero mean, unit std). On unit-scale inputs
    (the return rescaled to u) the raw policy learns the rule; on the returns' raw scale, or
    states at 1000 +- 100, it does not, where the normalised policy does (the test above)."""
    s, a, g = data
    hs, hg = held_out
    raw = dataclasses.replace(TINY, normalize_inputs=False)
    model = train_policy(s, a, _u(g), raw, seed=0)
    np.testing.assert_array_equal(np.asarray(model.obs_mean), 0.0)
    np.testing.assert_array_equal(np.asarray(model.obs_std), 1.0)
    assert float(model.ret_mean) == 0.0 and float(model.ret_std) == 1.0
    assert np.abs(act(model, hs, _u(hg)) - rule(hs, hg)).mean(axis=0).max() < 0.05
    for states, labels, held in (
        (s, g, (hs, hg)),
        (1000 + 100 * s, _u(g), (1000 + 100 * hs, _u(hg))),
    ):
        off = train_policy(states, a, labels, raw, seed=0)
        assert np.abs(act(off, *held) - rule(hs, hg)).mean() > 0.1


def test_single_state_and_scalar_target(rvs_model, held_out):
    hs, hg = held_out
    batch = act(rvs_model, hs[:5], np.full(5, hg[0]))
    np.testing.assert_array_equal(act(rvs_model, hs[:5], hg[0]), batch)
    one = act(rvs_model, hs[0], hg[0])
    assert one.shape == (2,)
    np.testing.assert_allclose(one, batch[0], rtol=1e-6, atol=1e-6)


def test_act_clips_to_action_bound(rvs_model, held_out):
    hs, _ = held_out
    clipped = rvs_model.replace(config=dataclasses.replace(rvs_model.config, action_bound=0.3))
    actions = act(clipped, hs, G_HIGH)  # the rule asks for up to 0.9 here
    assert np.abs(actions).max() <= 0.3
    assert np.isclose(np.abs(actions[:, 1]).min(), 0.3)


# ---------------------------------------------------------------- BC


def test_bc_ignores_return_and_fits_conditional_mean(bc_model, held_out):
    hs, _ = held_out
    a_none = act(bc_model, hs)
    for target in (G_LOW, G_HIGH, np.linspace(-1e4, 1e4, len(hs))):
        np.testing.assert_array_equal(act(bc_model, hs, target), a_none)
    # E[a | s] with u ~ U(-1, 1) symmetric: (0.5 s0, 0)
    expected = np.stack([0.5 * hs[:, 0], np.zeros(len(hs))], axis=1)
    assert np.abs(a_none - expected).mean(axis=0).max() < 0.06


def test_bc_std_absorbs_the_return_explained_spread(bc_model):
    # Var[a | s] under BC: the part the return explains becomes noise.
    u = np.linspace(-1, 1, 200001)
    expected = np.sqrt([0.16 / 3 + NOISE**2, 0.49 * np.mean(np.tanh(4 * u) ** 2) + NOISE**2])
    np.testing.assert_allclose(policy_std(bc_model), expected, rtol=0.15)


def test_bc_trains_without_returns(data):
    s, a, _ = data
    config = dataclasses.replace(TINY, conditioned=False, epochs=1)
    model = train_policy(s, a, None, config, seed=0)
    assert act(model, s[:3]).shape == (3, 2)


# ---------------------------------------------------------------- %BC


def test_top_fraction_mask_hand_example():
    ids = np.array([0, 0, 1, 1, 1, 2, 3, 3])
    returns = np.array([5.0, 9.0, 9.0, 1.0])
    # 1 of 4: episodes 1 and 2 tie at 9, the lower index wins
    expected = [False, False, True, True, True, False, False, False]
    np.testing.assert_array_equal(top_fraction_mask(ids, returns, 0.25), expected)
    # ceil(0.5 * 4) = 2: both 9s
    expected = [False, False, True, True, True, True, False, False]
    np.testing.assert_array_equal(top_fraction_mask(ids, returns, 0.5), expected)
    # ceil(0.6 * 4) = 3: 9, 9, 5
    expected = [True, True, True, True, True, True, False, False]
    np.testing.assert_array_equal(top_fraction_mask(ids, returns, 0.6), expected)
    # at least one trajectory, all at fraction 1
    assert top_fraction_mask(ids, returns, 1e-9).sum() == 3
    assert top_fraction_mask(ids, returns, 1.0).all()


def test_top_fraction_mask_ranks_only_episodes_with_steps():
    ids = np.array([1, 1, 2])
    returns = np.array([100.0, 3.0, 7.0])  # episode 0 has no steps
    np.testing.assert_array_equal(top_fraction_mask(ids, returns, 0.5), [False, False, True])


def test_top_fraction_mask_float_rounding():
    # 0.1 * 30 is 3.0000000000000004 in floating point: still 3 episodes, not 4
    ids = np.arange(30)
    assert top_fraction_mask(ids, np.arange(30.0), 0.1).sum() == 3


@pytest.mark.parametrize(
    ("ids", "returns", "fraction"),
    [
        ([0, 1], [1.0, 2.0], 0.0),
        ([0, 1], [1.0, 2.0], 1.5),
        ([0, 2], [1.0, 2.0], 0.5),
        ([0, -1], [1.0, 2.0], 0.5),
        ([0.0, 1.0], [1.0, 2.0], 0.5),
        ([0, 1], [1.0, np.nan], 0.5),
    ],
)
def test_top_fraction_mask_rejects_bad_input(ids, returns, fraction):
    with pytest.raises(SuperbError):
        top_fraction_mask(np.array(ids), np.array(returns), fraction)


@settings(max_examples=60, deadline=None)
@given(
    lengths=st.lists(st.integers(1, 5), min_size=1, max_size=12),
    returns=st.lists(st.integers(-3, 3), min_size=12, max_size=12),
    fraction=st.floats(0.01, 1.0),
)
def test_top_fraction_mask_properties(lengths, returns, fraction):
    ids = np.repeat(np.arange(len(lengths)), lengths)
    episode_returns = np.array(returns[: len(lengths)], dtype=float)
    mask = top_fraction_mask(ids, episode_returns, fraction)
    kept = np.unique(ids[mask])
    assert len(kept) == max(1, math.ceil(fraction * len(lengths) - 1e-9))
    # whole episodes only, and every kept return >= every dropped return
    np.testing.assert_array_equal(mask, np.isin(ids, kept))
    dropped = np.setdiff1d(np.arange(len(lengths)), kept)
    if dropped.size:
        assert episode_returns[kept].min() >= episode_returns[dropped].max()


def test_filtered_bc_reproduces_top_trajectories():
    rng = np.random.default_rng(3)
    episodes, length = 20, 200
    ids = np.repeat(np.arange(episodes), length)
    episode_returns = rng.permutation(episodes).astype(float)
    top = episode_returns >= 16  # the best 4 of 20 = 20%
    s = rng.uniform(-1, 1, (episodes * length, OBS_DIM))
    offset = np.where(top[ids], 0.6, -0.5)
    a = (0.3 * s[:, 0] + offset + rng.normal(0, NOISE, len(s)))[:, None]
    config = dataclasses.replace(TINY, conditioned=False, filter_top_fraction=0.2)
    filtered = train_policy(
        s, a, None, config, seed=0, trajectory_ids=ids, trajectory_scores=episode_returns
    )
    hs, _, _ = make_data(4, 500)
    top_rule = 0.3 * hs[:, 0] + 0.6
    assert np.abs(act(filtered, hs)[:, 0] - top_rule).mean() < 0.05
    # control: plain BC on the same data learns the mixture (0.2 * 0.6 + 0.8 * -0.5 = -0.28)
    plain = train_policy(
        s, a, None, dataclasses.replace(config, filter_top_fraction=None, epochs=5), seed=0
    )
    assert np.abs(act(plain, hs)[:, 0] - top_rule).mean() > 0.5


def test_filter_needs_episode_information(data):
    s, a, g = data
    with pytest.raises(SuperbError, match="trajectory_ids"):
        train_policy(s, a, g, dataclasses.replace(TINY, filter_top_fraction=0.1), seed=0)


# ---------------------------------------------------------------- Gaussian likelihood


@pytest.fixture(scope="module")
def noisy_model():
    rng = np.random.default_rng(5)
    s = rng.uniform(-1, 1, (N, OBS_DIM))
    a = (0.5 * s[:, 0] + rng.normal(0, 0.2, N))[:, None]
    config = dataclasses.replace(TINY, conditioned=False, learning_rate=1e-2, batch_size=128)
    return train_policy(s, a, None, config, seed=0)


def test_gaussian_std_approaches_noise_std(noisy_model):
    np.testing.assert_allclose(policy_std(noisy_model), [0.2], rtol=0.1)


def test_log_prob_matches_entropy_of_the_noise(noisy_model):
    rng = np.random.default_rng(6)
    s = rng.uniform(-1, 1, (5000, OBS_DIM))
    a = (0.5 * s[:, 0] + rng.normal(0, 0.2, 5000))[:, None]
    # E[log N(a; f(s), 0.2^2)] = -0.5 log(2 pi e 0.04) = 0.19
    expected = -0.5 * math.log(2 * math.pi * math.e * 0.2**2)
    values = log_prob(noisy_model, s, a)
    assert values.shape == (5000,)
    assert abs(values.mean() - expected) < 0.05


def _normal_cdf(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.vectorize(math.erf)(x / math.sqrt(2.0)))


def test_sampled_actions_follow_the_fitted_gaussian(noisy_model):
    """Samples at one state have the data's law: mean 0.5 s_0, std 0.2, cut to the bound."""
    state = np.array([[0.8, 0.0, 0.0]])
    states = np.repeat(state, 20_000, axis=0)
    samples = sample_actions(noisy_model, states, None, np.random.default_rng(1))[:, 0]
    mean, std = act(noisy_model, state)[0, 0], policy_std(noisy_model)[0]
    assert abs(samples.mean() - 0.5 * 0.8) < 0.03  # the data's conditional mean
    assert abs(samples.std() - 0.2) < 0.03  # the data's noise
    for x in (0.1, 0.3, 0.4, 0.5, 0.7):  # the empirical CDF is the model's Gaussian
        empirical = np.mean(samples <= x)
        assert abs(empirical - _normal_cdf(np.array((x - mean) / std))) < 0.015, x
    far = sample_actions(
        noisy_model, np.repeat([[2.0, 0.0, 0.0]], 20_000, 0), None, np.random.default_rng(2)
    )
    assert far.max() == 1.0 and far.min() >= -1.0  # clipped to the action bound
    # a seeded generator gives the same actions; another seed others
    again = sample_actions(noisy_model, states, None, np.random.default_rng(1))[:, 0]
    np.testing.assert_array_equal(samples, again)
    other = sample_actions(noisy_model, states, None, np.random.default_rng(3))[:, 0]
    assert not np.array_equal(samples, other)


def test_sampling_an_mse_policy_raises(data):
    s, a, g = data
    model = train_policy(s, a, g, dataclasses.replace(TINY, loss="mse", epochs=1), seed=0)
    with pytest.raises(SuperbError, match="no action distribution"):
        sample_actions(model, s[:2], g[:2], np.random.default_rng(0))


def test_mse_policy_has_unit_std(data):
    s, a, g = data
    model = train_policy(s, a, g, dataclasses.replace(TINY, loss="mse", epochs=1), seed=0)
    np.testing.assert_array_equal(policy_std(model), [1.0, 1.0])


# ---------------------------------------------------------------- determinism, checkpoints


def _leaves(model):
    return [np.asarray(x) for x in jax.tree.leaves(model.params)]


def test_same_seed_same_parameters_other_seed_different(data):
    s, a, g = data
    config = dataclasses.replace(TINY, epochs=2)
    losses: list[list[float]] = [[], []]
    first, second = (
        train_policy(s, a, g, config, seed=7, log=lambda e, info, k=k: losses[k].append(info))
        for k in range(2)
    )
    for x, y in zip(_leaves(first), _leaves(second), strict=True):
        np.testing.assert_array_equal(x, y)
    assert losses[0] == losses[1] and len(losses[0]) == 2
    other = train_policy(s, a, g, config, seed=8)
    assert not all(
        np.array_equal(x, y) for x, y in zip(_leaves(first), _leaves(other), strict=True)
    )


def test_logged_loss_decreases(data):
    s, a, g = data
    logged: list[tuple[int, float]] = []
    train_policy(
        s, a, g, TINY, seed=0, log=lambda epoch, info: logged.append((epoch, info["loss"]))
    )
    assert [epoch for epoch, _ in logged] == list(range(1, TINY.epochs + 1))
    assert logged[-1][1] < logged[0][1] - 1.0


def test_periodic_evaluation_compiles_the_policy_once(data):
    """A model handed to on_epoch must keep one pytree structure and shape every epoch: a
    growing training-history leaf made every periodic evaluation compile again."""
    from superb.agents import rvs

    s, a, g = data
    rvs._act.clear_cache()
    train_policy(
        s, a, g, dataclasses.replace(TINY, epochs=3), seed=0,
        on_epoch=lambda epoch, model: act(model, s[:8], g[:8]), every=1,
    )  # fmt: skip
    assert rvs._act._cache_size() == 1


def test_checkpoint_round_trip(tmp_path, rvs_model, bc_model, held_out):
    hs, hg = held_out
    for model in (rvs_model, bc_model):
        path = tmp_path / "policy.msgpack"
        save_policy(path, model, {"dataset": "toy", "seed": 0})
        loaded = load_policy(path)
        assert loaded.config == model.config
        np.testing.assert_array_equal(act(loaded, hs, hg), act(model, hs, hg))
        assert read_policy_metadata(path) == {"dataset": "toy", "seed": 0}


def test_truncated_or_foreign_checkpoint_raises(tmp_path, rvs_model):
    path = tmp_path / "policy.msgpack"
    save_policy(path, rvs_model)
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(DataError):
        load_policy(path)
    foreign = tmp_path / "other.msgpack"
    save_checkpoint(foreign, {"w": np.zeros(3)}, {"kind": "qrn"})
    with pytest.raises(DataError, match="kind"):
        load_policy(foreign)


def test_checkpoint_with_mismatched_parameters_raises(tmp_path, rvs_model):
    path = tmp_path / "policy.msgpack"
    wider = dataclasses.replace(rvs_model.config, hidden=(32, 64))
    save_policy(path, rvs_model.replace(config=wider))
    with pytest.raises(DataError, match="parameters"):
        load_policy(path)
    save_policy(path, rvs_model)
    state, info = load_checkpoint(path)
    del state["obs_std"]
    save_checkpoint(path, state, info)
    with pytest.raises(DataError, match="parameter names"):
        load_policy(path)


# ---------------------------------------------------------------- validation


@pytest.mark.parametrize(
    "kwargs",
    [
        {"hidden": (64, 0)},
        {"hidden": (64.0,)},
        {"hidden": "64"},
        {"learning_rate": 0.0},
        {"learning_rate": float("nan")},
        {"weight_decay": -1e-4},
        {"batch_size": 0},
        {"batch_size": 2.5},
        {"epochs": 0},
        {"epochs": True},
        {"loss": "laplace"},
        {"conditioned": 1},
        {"filter_top_fraction": 0.0},
        {"filter_top_fraction": 1.1},
        {"log_std_min": 2.0, "log_std_max": -5.0},
        {"log_std_min": float("-inf")},
        {"action_bound": 0.0},
    ],
)
def test_config_rejects_bad_values(kwargs):
    with pytest.raises(SuperbError):
        PolicyConfig(**kwargs)


def test_config_accepts_lists_and_round_trips_json():
    config = PolicyConfig(hidden=[8, 8], filter_top_fraction=0.1)
    assert config.hidden == (8, 8)
    assert PolicyConfig(**config.to_json()) == config


def test_bad_training_and_acting_inputs(data, rvs_model):
    s, a, g = data
    with pytest.raises(SuperbError, match="returns"):
        train_policy(s, a, None, TINY, seed=0)
    with pytest.raises(SuperbError):
        train_policy(s, a[:-1], g, TINY, seed=0)
    with pytest.raises(SuperbError):
        train_policy(s, a, np.where(np.arange(N) == 3, np.nan, g), TINY, seed=0)
    with pytest.raises(SuperbError, match="target"):
        act(rvs_model, s[:4])
    with pytest.raises(SuperbError):
        act(rvs_model, s[:4, :2], g[:4])
    with pytest.raises(SuperbError):
        act(rvs_model, s[:4], g[:3])


def test_constant_feature_and_progress_bar(data, capsys):
    s, a, g = data
    s = np.concatenate([s, np.full((N, 1), 5.0)], axis=1)  # zero spread: centred, not scaled
    model = train_policy(s, a, g, dataclasses.replace(TINY, epochs=2), seed=0, progress=True)
    # centred, not scaled: mean 5, std taken as 1 (dividing by its zero spread would give NaN)
    assert float(model.obs_mean[-1]) == 5.0 and float(model.obs_std[-1]) == 1.0
    np.testing.assert_allclose(model.obs_mean[:-1], s[:, :-1].mean(axis=0), rtol=1e-5)
    assert np.isfinite(act(model, s[:10], g[:10])).all()
    assert "policy" in capsys.readouterr().err


def test_a_shorter_run_is_the_prefix_of_a_longer_one(data):
    """The learning rate is constant and each epoch's shuffle is keyed by the epoch, so the
    policy after k of N epochs is the policy of a k-epoch run: an evaluation at epoch 25 of a
    100-epoch run scores quick-antmaze's 25-epoch policy."""
    s, a, g = data
    seen: dict[int, list[np.ndarray]] = {}  # copies: on_epoch's model lives for the call only

    def keep(epoch: int, model: PolicyModel) -> None:
        seen[epoch] = [np.array(leaf) for leaf in jax.tree_util.tree_leaves(model.params)]

    train_policy(s, a, g, dataclasses.replace(TINY, epochs=4), seed=3, on_epoch=keep, every=2)
    short = train_policy(s, a, g, dataclasses.replace(TINY, epochs=2), seed=3)
    prefix, final = seen[2], seen[4]
    shorter = jax.tree_util.tree_leaves(short.params)
    assert all(np.array_equal(x, y) for x, y in zip(prefix, shorter, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(prefix, final, strict=True))
