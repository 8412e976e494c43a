"""Tests of the IQL baseline against independent computations.

Every expected number here comes from a numpy formula or a closed-form solution of a small
MDP (the IQL fixed point by value iteration, the optimal values ``γ^k``, the expectile by
bisection), never from the trainer's own earlier output. Networks are tiny (2 x 16 to 2 x 64)
and runs short (at most 4000 updates), so the file takes seconds on 2 cores.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from superb.agents.iql import (
    HISTORY_KEYS,
    IQLConfig,
    act,
    expectile_loss,
    iql_preset,
    load_iql,
    q_value,
    read_iql_metadata,
    sample_actions,
    save_iql,
    train_iql,
    train_iql_on,
    value,
    with_run_discount,
)
from superb.common.checkpoint import save_checkpoint
from superb.data import Trajectories
from superb.errors import DataError, SuperbError

# ---------------------------------------------------------------------------- oracles


def numpy_expectile_loss(u: np.ndarray, tau: float) -> np.ndarray:
    """The IQL paper's L2_τ(u) = |τ - 1(u < 0)| u²."""
    return np.abs(tau - (u < 0).astype(np.float64)) * u**2


def expectile_by_bisection(
    x: np.ndarray, tau: float, weights: np.ndarray | None = None, iters: int = 200
) -> float:
    """The τ-expectile of a (weighted) sample: the root of τ E(x - v)+ = (1 - τ) E(v - x)+."""
    x = np.asarray(x, dtype=np.float64)
    w = np.ones_like(x) if weights is None else np.asarray(weights, dtype=np.float64)
    lo, hi = float(x.min()), float(x.max())
    for _ in range(iters):
        v = 0.5 * (lo + hi)
        g = tau * np.sum(w * np.maximum(x - v, 0)) - (1 - tau) * np.sum(w * np.maximum(v - x, 0))
        lo, hi = (v, hi) if g > 0 else (lo, v)
    return 0.5 * (lo + hi)


# ---------------------------------------------------------------------------- expectile loss


@pytest.mark.parametrize("tau", [0.1, 0.5, 0.7, 0.9, 0.99])
def test_expectile_loss_matches_the_paper_formula(tau: float) -> None:
    u = np.random.default_rng(1).normal(0, 3, 1000).astype(np.float32)
    got = np.asarray(expectile_loss(jnp.asarray(u), tau), dtype=np.float64)
    np.testing.assert_allclose(got, numpy_expectile_loss(u.astype(np.float64), tau), rtol=1e-6)


def test_expectile_loss_at_one_half_is_half_the_squared_error() -> None:
    u = np.random.default_rng(2).normal(0, 2, 1000).astype(np.float32)
    got = np.asarray(expectile_loss(jnp.asarray(u), 0.5), dtype=np.float64)
    np.testing.assert_allclose(got, 0.5 * u.astype(np.float64) ** 2, rtol=1e-6)


def _fit_constant(x: np.ndarray, tau: float) -> float:
    """Minimise mean L2_τ(x - v) over a constant v by gradient descent (5000 steps, rate 0.5)."""
    xs = jnp.asarray(x, jnp.float32)
    grad = jax.grad(lambda v: jnp.mean(expectile_loss(xs - v, tau)))
    v = jax.lax.fori_loop(0, 5000, lambda _, v: v - 0.5 * grad(v), jnp.float32(0.0))
    return float(v)


def test_expectile_regression_of_a_constant_recovers_mean_and_expectile() -> None:
    x = np.random.default_rng(3).exponential(2.0, 4000)  # skewed: mean and expectiles differ
    assert _fit_constant(x, 0.5) == pytest.approx(x.mean(), abs=1e-4)
    target = expectile_by_bisection(x, 0.9)
    assert target > x.mean() + 1.0  # the 0.9-expectile is far from the mean here
    assert _fit_constant(x, 0.9) == pytest.approx(target, abs=1e-4)


# ---------------------------------------------------------------------------- a chain MDP

K = 6  # states 0..5; state 5 is the goal
GOAL = K - 1
GAMMA = 0.9
PER_STATE = 200
EYE = np.eye(K)
CHAIN = IQLConfig(
    hidden=(64, 64),
    learning_rate=1e-3,
    steps=4000,
    chunk_steps=2000,
    discount=GAMMA,
    expectile=0.9,
    temperature=10.0,
)


def chain_data(seed: int = 0) -> tuple[np.ndarray, ...]:
    """A 1-D chain, states one-hot encoded; an action's sign moves right (> 0) or left.

    States ``0..4`` are visited ``PER_STATE`` times each by a random behaviour policy: half
    the actions are ``+U(0, 1)``, half ``-U(0, 1)``. Moving right from 4 enters the goal 5:
    reward 1 and the episode ends (mask 0); every other reward is 0; moving left from 0 stays
    at 0. The optimal action is "right" in every state and ``V*(s) = γ^(4 - s)``.
    """
    rng = np.random.default_rng(seed)
    states = np.repeat(np.arange(GOAL), PER_STATE)
    signs = np.tile(np.repeat([1.0, -1.0], PER_STATE // 2), GOAL)
    actions = (signs * rng.uniform(0, 1, states.size))[:, None]
    successors = np.where(signs > 0, states + 1, np.maximum(states - 1, 0))
    rewards = (successors == GOAL).astype(np.float64)
    masks = successors != GOAL
    return EYE[states], actions, rewards, EYE[successors], masks


@functools.cache
def chain_fixed_point(tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """IQL's exact fixed point on the chain: ``(V, Q_right, Q_left)`` of states 0..4.

    The critic's value of an action depends only on its sign, and the data holds each sign
    with probability 1/2, so ``V(s)`` is the τ-expectile of the two-point distribution
    ``{Q(s, right), Q(s, left)}`` (computed by bisection) and
    ``Q(s, a) = r + γ m V(s')``. Iterated to convergence.
    """
    v = np.zeros(K)
    for _ in range(200):  # a γ-contraction: 0.9^200 < 1e-9
        right = np.array([1.0 if s + 1 == GOAL else GAMMA * v[s + 1] for s in range(GOAL)])
        left = np.array([GAMMA * v[max(s - 1, 0)] for s in range(GOAL)])
        pairs = zip(right, left, strict=True)
        v[:GOAL] = [expectile_by_bisection(np.array(pair), tau, iters=60) for pair in pairs]
    return v[:GOAL], right, left


def awr_mean_action(
    v: np.ndarray, right: np.ndarray, left: np.ndarray, beta: float, cap: float
) -> np.ndarray:
    """The weighted-likelihood Gaussian's mean: ``E_w[a]`` with ``w = min(e^(βA), cap)``.

    Actions of each sign are uniform with mean ±1/2, so the mean of the advantage-weighted
    action distribution at each state is ``(w_r / 2 - w_l / 2) / (w_r + w_l)``.
    """
    w_right = np.minimum(np.exp(beta * (right - v)), cap)
    w_left = np.minimum(np.exp(beta * (left - v)), cap)
    return 0.5 * (w_right - w_left) / (w_right + w_left)


@pytest.fixture(scope="module")
def chain_model():
    return train_iql(*chain_data(), CHAIN, seed=0)


def test_chain_value_matches_the_iql_fixed_point(chain_model) -> None:
    v_fixed, _, _ = chain_fixed_point(0.9)
    v_star = GAMMA ** (GOAL - 1 - np.arange(GOAL))
    assert np.abs(v_fixed - v_star).max() > 0.05  # the two are distinguishable at τ = 0.9
    np.testing.assert_allclose(value(chain_model, EYE[:GOAL]), v_fixed, atol=0.04)


def test_chain_policy_moves_right_everywhere(chain_model) -> None:
    v, right, left = chain_fixed_point(0.9)
    actions = act(chain_model, EYE[:GOAL])
    assert actions.shape == (GOAL, 1)
    assert (actions[:, 0] > 0.05).all(), actions[:, 0]
    expected = awr_mean_action(v, right, left, CHAIN.temperature, CHAIN.max_weight)
    np.testing.assert_allclose(actions[:, 0], expected, atol=0.1)


def test_sampled_actions_follow_the_actor_gaussian(chain_model) -> None:
    """At one state: mean = the deterministic action, std = exp(log_std), clipped to [-1, 1]."""
    states = np.repeat(EYE[:1], 20_000, axis=0)
    samples = sample_actions(chain_model, states, np.random.default_rng(0))[:, 0]
    mean = act(chain_model, EYE[:1])[0, 0]
    std = float(np.exp(np.asarray(chain_model.params["actor"]["params"]["log_std"]))[0])
    assert samples.min() >= -1.0 and samples.max() <= 1.0
    assert -1.0 < mean < 1.0  # so the CDF is checked at the mean at least
    for x in (mean - std, mean, mean + 0.5 * std):
        if -1.0 < x < 1.0:  # inside the box the clipped law's CDF is the Gaussian's
            expected = 0.5 * (1.0 + math.erf((x - mean) / (std * math.sqrt(2.0))))
            assert abs(np.mean(samples <= x) - expected) < 0.015, x
    again = sample_actions(chain_model, states, np.random.default_rng(0))
    np.testing.assert_array_equal(samples, again[:, 0])


def test_chain_q_values_match_the_fixed_point(chain_model) -> None:
    _, right, left = chain_fixed_point(0.9)
    states = EYE[:GOAL]
    q_right = q_value(chain_model, states, np.full((GOAL, 1), 0.5))
    q_left = q_value(chain_model, states, np.full((GOAL, 1), -0.5))
    np.testing.assert_allclose(q_right, right, atol=0.04)
    np.testing.assert_allclose(q_left, left, atol=0.04)


def test_chain_value_approaches_optimal_for_tau_near_one() -> None:
    model = train_iql(*chain_data(), dataclasses.replace(CHAIN, expectile=0.99), seed=0)
    v_star = GAMMA ** (GOAL - 1 - np.arange(GOAL))
    np.testing.assert_allclose(value(model, EYE[:GOAL]), v_star, atol=0.03)
    assert (act(model, EYE[:GOAL])[:, 0] > 0.05).all()


# ---------------------------------------------------------------------------- masks


def test_terminal_steps_do_not_bootstrap_but_timeouts_do() -> None:
    """Three kinds of one-step episodes (one-hot states A, A', B; C only as a successor).

    A: reward 1, terminal, stored successor B.  A': reward 1, *timeout*, successor B.
    B: reward 5, terminal. Exactly: Q(B) = 5, Q(A) = 1 (no bootstrap although V(B) = 5) and
    Q(A') = 1 + γ·5 (a timeout bootstraps from its successor).
    """
    repeats, gamma = 100, 0.9
    rng = np.random.default_rng(4)
    kinds = np.tile([0, 1, 2], repeats)
    eye = np.eye(4)
    data = Trajectories.from_arrays(
        observations=eye[kinds],
        actions=rng.uniform(-1, 1, (kinds.size, 2)),
        rewards=np.array([1.0, 1.0, 5.0])[kinds],
        terminals=kinds != 1,
        timeouts=kinds == 1,
        next_observations=eye[np.where(kinds == 2, 3, 2)],
    )
    config = IQLConfig(
        hidden=(32, 32), learning_rate=1e-3, steps=2000, chunk_steps=1000, discount=gamma
    )
    model = train_iql_on(data, config, seed=0)
    probe = rng.uniform(-1, 1, (8, 2))
    for kind, expected in [(0, 1.0), (1, 1.0 + gamma * 5.0), (2, 5.0)]:
        states = np.repeat(eye[kind : kind + 1], len(probe), axis=0)
        np.testing.assert_allclose(q_value(model, states, probe), expected, atol=0.05)
        np.testing.assert_allclose(value(model, eye[kind]), expected, atol=0.05)


# ---------------------------------------------------------------------------- determinism

TINY = IQLConfig(hidden=(16, 16), steps=200, chunk_steps=100, batch_size=32)


def _tiny_data() -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(5)
    n = 300
    obs = rng.normal(size=(n, 3))
    return (
        obs,
        rng.uniform(-1, 1, (n, 2)),
        rng.normal(size=n),
        rng.normal(size=(n, 3)),
        rng.random(n) > 0.1,
    )


def _leaves(model) -> list[np.ndarray]:
    return [np.asarray(x) for x in jax.tree.leaves(model.params)]


def test_same_seed_gives_identical_parameters_and_another_seed_does_not() -> None:
    data = _tiny_data()
    first, again, other = (train_iql(*data, TINY, seed=s) for s in (7, 7, 8))
    assert all(np.array_equal(a, b) for a, b in zip(_leaves(first), _leaves(again), strict=True))
    for key in (*HISTORY_KEYS, "step"):
        np.testing.assert_array_equal(first.history[key], again.history[key])
    assert not any(
        np.array_equal(a, b) for a, b in zip(_leaves(first), _leaves(other), strict=True)
    )


def test_grouping_of_updates_into_chunks_does_not_change_the_result() -> None:
    data = _tiny_data()
    chunked = train_iql(*data, TINY, seed=7)
    whole = train_iql(*data, dataclasses.replace(TINY, chunk_steps=200), seed=7)
    for a, b in zip(_leaves(chunked), _leaves(whole), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-6)
    np.testing.assert_array_equal(chunked.history["step"], [100, 200])
    np.testing.assert_array_equal(whole.history["step"], [200])


def test_target_critic_trails_the_critic_by_polyak_averaging() -> None:
    """After one update from identical copies: target = (1 - tau) * init + tau * critic."""
    config = dataclasses.replace(TINY, steps=1, chunk_steps=1, tau=0.25)
    model = train_iql(*_tiny_data(), config, seed=3)
    # the critic after one Adam step moved each weight by about the learning rate
    critic = jax.tree.leaves(model.params["critic"])
    target = jax.tree.leaves(model.params["target_critic"])
    init = jax.tree.leaves(
        train_iql(*_tiny_data(), dataclasses.replace(config, learning_rate=1e-30), seed=3).params[
            "critic"
        ]
    )
    for c, t, i in zip(critic, target, init, strict=True):
        np.testing.assert_allclose(t, 0.75 * np.asarray(i) + 0.25 * np.asarray(c), atol=1e-6)


# ---------------------------------------------------------------------------- checkpoints


def test_checkpoint_round_trip(chain_model, tmp_path) -> None:
    path = tmp_path / "iql.msgpack"
    save_iql(path, chain_model, {"dataset": "chain"})
    loaded = load_iql(path)
    states = np.random.default_rng(6).random((7, K))
    np.testing.assert_array_equal(act(loaded, states), act(chain_model, states))
    np.testing.assert_array_equal(value(loaded, states), value(chain_model, states))
    probe = np.full((7, 1), 0.3)
    np.testing.assert_array_equal(
        q_value(loaded, states, probe, target=True),
        q_value(chain_model, states, probe, target=True),
    )
    assert loaded.config == chain_model.config
    for key in (*HISTORY_KEYS, "step"):
        np.testing.assert_array_equal(loaded.history[key], chain_model.history[key])
    assert read_iql_metadata(path) == {"dataset": "chain"}


def test_truncated_or_foreign_checkpoints_raise_data_error(chain_model, tmp_path) -> None:
    path = tmp_path / "iql.msgpack"
    save_iql(path, chain_model)
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(DataError):
        load_iql(path)
    foreign = tmp_path / "other.msgpack"
    save_checkpoint(foreign, {"w": np.zeros(3, np.float32)}, {"kind": "something-else"})
    with pytest.raises(DataError):
        load_iql(foreign)


# ---------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    "bad",
    [
        {"hidden": (0, 4)},
        {"hidden": "256"},
        {"learning_rate": 0.0},
        {"batch_size": 0},
        {"steps": 1.5},
        {"chunk_steps": 0},
        {"discount": 1.0},
        {"discount": -0.1},
        {"expectile": 1.0},
        {"expectile": 0.0},
        {"temperature": -1.0},
        {"temperature": float("nan")},
        {"max_weight": 0.0},
        {"tau": 0.0},
        {"tau": 1.5},
        {"tanh_mean": 1},
        {"normalize_observations": "yes"},
        {"log_std_min": 2.0, "log_std_max": -5.0},
    ],
)
def test_invalid_config_raises(bad: dict) -> None:
    with pytest.raises(SuperbError):
        IQLConfig(**bad)


def test_config_round_trips_through_json() -> None:
    config = IQLConfig(hidden=(8, 4), expectile=0.7)
    assert IQLConfig(**config.to_json()) == config
    assert IQLConfig(hidden=[8, 4]) == IQLConfig(hidden=(8, 4))


def test_presets() -> None:
    paper = iql_preset("paper")
    assert (paper.steps, paper.expectile, paper.temperature) == (1_000_000, 0.9, 10.0)
    assert (paper.hidden, paper.batch_size, paper.learning_rate) == ((256, 256), 256, 3e-4)
    assert (paper.discount, paper.tau, paper.max_weight) == (0.99, 0.005, 100.0)
    locomotion = iql_preset("paper-locomotion")
    assert (locomotion.expectile, locomotion.temperature) == (0.7, 3.0)
    quick = iql_preset("quick")
    assert quick.hidden == (256, 256) and quick.steps < paper.steps
    assert quick.discount is None  # the run's label discount
    with pytest.raises(SuperbError):
        iql_preset("fast")


def test_run_discount_resolution() -> None:
    follow = IQLConfig(discount=None)
    assert with_run_discount(follow, 0.997).discount == 0.997
    assert with_run_discount(follow, 1.0).discount == 0.99  # undiscounted labels: not valid
    assert with_run_discount(IQLConfig(discount=0.95), 0.997).discount == 0.95  # explicit wins
    obs, actions, rewards, next_obs, masks = _tiny_data()
    with pytest.raises(SuperbError, match="discount is None"):
        train_iql(
            obs, actions, rewards, next_obs, masks, dataclasses.replace(TINY, discount=None), 0
        )


def test_invalid_training_inputs_raise() -> None:
    obs, actions, rewards, next_obs, masks = _tiny_data()
    with pytest.raises(SuperbError, match="actions"):
        train_iql(obs, 2 * actions, rewards, next_obs, masks, TINY, 0)
    with pytest.raises(SuperbError, match="masks"):
        train_iql(obs, actions, rewards, next_obs, masks * 0.5, TINY, 0)
    with pytest.raises(SuperbError, match="rewards"):
        train_iql(obs, actions, rewards[:-1], next_obs, masks, TINY, 0)
    with pytest.raises(SuperbError, match="next_observations"):
        train_iql(obs, actions, rewards, next_obs[:, :2], masks, TINY, 0)
    bad = rewards.copy()
    bad[3] = np.nan
    with pytest.raises(SuperbError, match="rewards"):
        train_iql(obs, actions, bad, next_obs, masks, TINY, 0)
    with pytest.raises(SuperbError, match="config"):
        train_iql(obs, actions, rewards, next_obs, masks, {"steps": 1}, 0)


def test_public_update_is_one_step_of_the_trainer() -> None:
    """create + update, the agent API, take the same step as the scanned trainer's first."""
    import jax.numpy as jnp

    from superb.agents import iql

    config = iql.IQLConfig(hidden=(8,), steps=1, chunk_steps=1, batch_size=4)
    key = jax.random.key(0)
    rng = np.random.default_rng(0)
    batch = {
        "observations": jnp.asarray(rng.normal(size=(4, 3)), jnp.float32),
        "actions": jnp.asarray(rng.uniform(-1, 1, (4, 2)), jnp.float32),
        "rewards": jnp.asarray(rng.normal(size=4), jnp.float32),
        "next_observations": jnp.asarray(rng.normal(size=(4, 3)), jnp.float32),
        "masks": jnp.ones(4, jnp.float32),
    }
    state = iql.create(config, key, 3, 2)
    new, info = iql.update(state, batch, config)
    params, _, reference = iql._update(state.params, state.opt_states, batch, config)
    for a, b in zip(jax.tree.leaves(new.params), jax.tree.leaves(params), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-6, atol=1e-7)
    assert set(info) == set(iql.HISTORY_KEYS)
    assert float(info["critic_loss"]) == pytest.approx(float(reference["critic_loss"]), rel=1e-6)
    changed = [
        not np.array_equal(np.asarray(a), np.asarray(b))
        for a, b in zip(jax.tree.leaves(new.params), jax.tree.leaves(state.params), strict=True)
    ]
    assert any(changed)
