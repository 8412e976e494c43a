"""Tests of the CQL baseline against independent computations.

Expected numbers come from numpy formulas (the logsumexp penalty, the TD target), closed forms
(the penalty of a constant critic, the optimum of a one-step bandit, the values of one-step
episodes) or a comparison run of the same learner without the penalty, never from the
trainer's own earlier output. Every trained model shares one config up to the traced penalty
settings (``cql_alpha``, ``target_action_gap``) and the number of updates, and 512-transition
datasets of one-dimensional states and actions, so the file compiles the scanned trainer
once and takes seconds of training on 2 cores (the compile dominates).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from superb.agents.cql import (
    HISTORY_KEYS,
    CQLConfig,
    act,
    cql_penalty,
    cql_preset,
    create,
    load_cql,
    q_value,
    read_cql_metadata,
    sample_actions,
    save_cql,
    sparse_goal_rewards,
    td_target,
    train_cql,
    train_cql_on,
    update,
    with_run_discount,
)
from superb.common.checkpoint import save_checkpoint
from superb.data import Trajectories
from superb.errors import DataError, SuperbError

# ---------------------------------------------------------------------------- oracles


def numpy_logsumexp(x: np.ndarray, axis: int = -1) -> np.ndarray:
    m = np.max(x, axis=axis, keepdims=True)
    return (m + np.log(np.sum(np.exp(x - m), axis=axis, keepdims=True))).squeeze(axis)


# ---------------------------------------------------------------------------- the penalty


@pytest.mark.parametrize("temperature", [1.0, 0.5])
def test_penalty_is_the_importance_weighted_logsumexp(temperature: float) -> None:
    rng = np.random.default_rng(0)
    q_sampled = rng.normal(0, 3, (2, 5, 30))  # (critics, B, K)
    log_densities = rng.normal(0, 1, (5, 30))
    q_data = rng.normal(0, 3, (2, 5))
    got = cql_penalty(
        jnp.asarray(q_sampled, jnp.float32),
        jnp.asarray(log_densities, jnp.float32),
        jnp.asarray(q_data, jnp.float32),
        temperature,
    )
    scaled = (q_sampled - log_densities[None]) / temperature
    expected = temperature * numpy_logsumexp(scaled) - q_data
    np.testing.assert_allclose(np.asarray(got), expected, rtol=1e-5, atol=1e-5)


def test_penalty_of_a_constant_critic_under_uniform_sampling() -> None:
    """Q = c everywhere, K uniform actions in [-1, 1]^A (density 2^-A): the penalty is
    ``T log K + A log 2`` whatever c (no conservatism is needed where Q is flat)."""
    k, a, t = 10, 3, 0.7
    for c in (-4.0, 0.0, 2.5):
        got = cql_penalty(
            jnp.full((1, k), c), jnp.full((1, k), -a * math.log(2.0)), jnp.full((1,), c), t
        )
        assert float(got[0]) == pytest.approx(t * math.log(k) + a * math.log(2.0), rel=1e-5)


def test_penalty_clip_floors_each_states_term() -> None:
    """CORL's cql_clip_diff_min: a state whose data Q towers over the sampled ones (a term of
    about -300 here) counts as -200; the others are unchanged. Hand-computed: two uniform
    actions of density 1/2 (A = 1) with Q = 0 give log(2 e^(log 2)) = 2 log 2."""
    q_sampled = jnp.zeros((3, 2))
    log_densities = jnp.full((3, 2), -math.log(2.0))
    q_data = jnp.array([300.0, 1.0, -50.0])
    plain = 2 * math.log(2.0) - np.array([300.0, 1.0, -50.0])
    got = cql_penalty(q_sampled, log_densities, q_data, 1.0, clip_min=-200.0)
    np.testing.assert_allclose(np.asarray(got), [-200.0, plain[1], plain[2]], rtol=1e-6)
    unclipped = cql_penalty(q_sampled, log_densities, q_data, 1.0)
    np.testing.assert_allclose(np.asarray(unclipped), plain, rtol=1e-6)


# ---------------------------------------------------------------------------- the TD target


def test_td_target_with_masks_and_the_max_backup() -> None:
    rewards = np.array([1.0, -0.5, 2.0, 0.0])
    masks = np.array([1.0, 0.0, 1.0, 1.0])
    # (critics, B, K): three actions sampled at each successor
    next_q = np.array(
        [
            [[3.0, 1.0, 4.0], [10.0, 11.0, 12.0], [-1.0, -2.0, 0.5], [0.0, 0.0, 0.0]],
            [[2.0, 5.0, 3.5], [12.0, 9.0, 13.0], [0.5, -3.0, 0.2], [1.0, -1.0, 2.0]],
        ]
    )
    as32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    y = td_target(as32(rewards), as32(masks), as32(next_q), 0.9)
    # min over critics: [2, 1, 3.5], [10, 9, 12], [-1, -3, 0.2], [0, -1, 0]; max over actions
    np.testing.assert_allclose(np.asarray(y), [1 + 0.9 * 3.5, -0.5, 2 + 0.9 * 0.2, 0.0], rtol=1e-6)
    expected = rewards + 0.9 * masks * next_q.min(axis=0).max(axis=-1)
    np.testing.assert_allclose(np.asarray(y), expected, rtol=1e-6)
    # one sampled action: the plain backup r + γ m min_j Q̄_j(s', a')
    single = td_target(as32(rewards), as32(masks), as32(next_q[..., :1]), 0.9)
    np.testing.assert_allclose(
        np.asarray(single), rewards + 0.9 * masks * next_q[..., 0].min(axis=0), rtol=1e-6
    )


def test_sparse_goal_rewards_are_corls_scale_and_bias() -> None:
    raw = np.array([0.0, 1.0, 0.0, 1.0])
    np.testing.assert_array_equal(sparse_goal_rewards(raw), [-5.0, 5.0, -5.0, 5.0])  # AntMaze
    np.testing.assert_array_equal(sparse_goal_rewards(raw, 1.0, -1.0), [-1.0, 0.0, -1.0, 0.0])
    with pytest.raises(SuperbError, match="0/1"):
        sparse_goal_rewards(sparse_goal_rewards(raw))  # already transformed


# ---------------------------------------------------------------------------- trained models

N = 512
# the same two configs (penalty on / off) for every trained model: one compile each
CONFIG = CQLConfig(
    actor_hidden=(32, 32),
    critic_hidden=(32, 32),
    actor_learning_rate=1e-3,
    critic_learning_rate=1e-3,
    batch_size=32,
    steps=600,
    chunk_steps=300,  # every run is a multiple of 300 updates: one compiled chunk
    discount=0.9,
    tau=0.05,  # the target critic follows within the 600 updates of the bootstrap test
    cql_alpha=1.0,
    lagrange=True,  # CORL's AntMaze setting; the weight alpha' cql_alpha adapts
    target_action_gap=0.8,
    backup="max",
    backup_n_actions=4,
)
PLAIN = dataclasses.replace(CONFIG, cql_alpha=0.0)  # the same learner without the penalty


def narrow_data(seed: int = 0) -> tuple[np.ndarray, ...]:
    """One-step episodes, s ~ U(-1, 1); the behaviour only takes actions in [-0.2, 0.2] and
    every reward is 1, so Q = 1 on the data and nothing is known about |a| > 0.2."""
    rng = np.random.default_rng(seed)
    s = rng.uniform(-1, 1, (N, 1))
    return s, rng.uniform(-0.2, 0.2, (N, 1)), np.ones(N), s, np.zeros(N)


def bandit_data(seed: int = 1) -> tuple[np.ndarray, ...]:
    """One-step episodes, s ~ U(-1, 1), a = s/2 + N(0, 0.2) clipped, r = -(a - s/2)^2."""
    rng = np.random.default_rng(seed)
    s = rng.uniform(-1, 1, (N, 1))
    a = np.clip(0.5 * s + rng.normal(0, 0.2, (N, 1)), -1, 1)
    return s, a, -((a - 0.5 * s) ** 2)[:, 0], s, np.zeros(N)


@pytest.fixture(scope="module")
def narrow_models():
    data = narrow_data()
    return train_cql(*data, CONFIG, seed=0), train_cql(*data, PLAIN, seed=0)


@pytest.fixture(scope="module")
def bandit_model():
    return train_cql(*bandit_data(), dataclasses.replace(CONFIG, steps=900), seed=0)


def _leaves(model) -> list[np.ndarray]:
    return [np.asarray(x) for x in jax.tree.leaves(model.params)]


def test_penalty_pushes_down_out_of_distribution_actions(narrow_models) -> None:
    """The data's actions lie in [-0.2, 0.2]: CQL's Q at a = ±0.9 falls well below its Q at
    the data (and below the unpenalised learner's there), which stays near the reward 1; the
    unpenalised learner leaves ±0.9 where extrapolation puts it, near 1 as well."""
    cql, plain = narrow_models
    states = np.linspace(-0.8, 0.8, 9)[:, None]
    ones = np.ones((9, 1))

    def at(model, action: float) -> float:
        return float(np.mean(q_value(model, states, action * ones)))

    for ood in (-0.9, 0.9):
        assert at(cql, ood) < at(cql, 0.0) - 1.0, (ood, at(cql, ood), at(cql, 0.0))
        assert at(cql, ood) < at(plain, ood) - 1.0, (ood, at(cql, ood), at(plain, ood))
        assert at(plain, ood) > at(plain, 0.0) - 0.3, (ood, at(plain, ood), at(plain, 0.0))
    assert at(plain, 0.0) == pytest.approx(1.0, abs=0.1)  # TD alone fits the reward
    assert at(cql, 0.0) > 0.8  # the data's values are not pushed down
    assert float(cql.history["cql_penalty"][-1]) < float(cql.history["cql_penalty"][0])


def test_bandit_policy_reaches_the_closed_form_optimum(bandit_model) -> None:
    """r = -(a - s/2)^2: the best action is c(s) = s/2, which the data's actions centre on.

    Tolerance 0.1, half the behaviour noise (0.2): the entropy bonus shifts the mean by a few
    hundredths and 900 updates leave a critic error of the same order. Any policy that
    ignores the state misses one of these states by at least 0.45, so it fails.
    """
    states = np.linspace(-0.9, 0.9, 7)[:, None]
    actions = act(bandit_model, states)
    assert actions.shape == (7, 1)
    errors = np.abs(actions[:, 0] - 0.5 * states[:, 0])
    assert errors.max() < 0.1, errors
    one = act(bandit_model, states[0])  # one state gives one action (float rounding aside)
    np.testing.assert_allclose(one, actions[0], rtol=1e-5)


def test_sampled_actions_are_tanh_gaussian_around_the_mean_action(bandit_model) -> None:
    """tanh is monotone, so the median of the samples is tanh(mean) = the deterministic
    action; the samples lie in (-1, 1) and the same generator seed repeats them."""
    states = np.full((20_000, 1), 0.4)
    samples = sample_actions(bandit_model, states, np.random.default_rng(0))
    assert samples.shape == (20_000, 1) and np.abs(samples).max() < 1.0
    assert np.median(samples) == pytest.approx(float(act(bandit_model, states[:1])[0, 0]), abs=0.01)
    assert samples.std() > 1e-3  # a distribution, not the mean action
    np.testing.assert_array_equal(
        samples, sample_actions(bandit_model, states, np.random.default_rng(0))
    )


def test_terminal_steps_do_not_bootstrap_but_timeouts_do() -> None:
    """One-step episodes from three states (A = -1, A' = 0, B = 1; C = 2 only a successor).

    A: reward 1, terminal, successor B. A': reward 1, *timeout*, successor B. B: reward 5,
    terminal. Without the penalty and with actions uniform on [-1, 1], Q(B, .) = 5,
    Q(A, .) = 1 and Q(A', .) = 1 + γ 5 (the max over the target's sampled actions of a flat
    Q(B, .) is 5 again).
    """
    rng = np.random.default_rng(4)
    kinds = np.arange(N) % 3
    data = Trajectories.from_arrays(
        observations=np.array([-1.0, 0.0, 1.0])[kinds][:, None],
        actions=rng.uniform(-1, 1, (N, 1)),
        rewards=np.array([1.0, 1.0, 5.0])[kinds],
        terminals=kinds != 1,
        timeouts=kinds == 1,
        next_observations=np.where(kinds == 2, 2.0, 1.0)[:, None],
    )
    # 900 updates: the critics start near Q = 0 (CORL's 1e-2 output layer) and A' must climb
    # to 5.5 through the target critic (steps are not compiled in: no new compile)
    model = train_cql_on(data, dataclasses.replace(PLAIN, steps=900), seed=0)
    probe = np.linspace(-0.8, 0.8, 5)[:, None]
    for state, expected in [(-1.0, 1.0), (0.0, 1.0 + 0.9 * 5.0), (1.0, 5.0)]:
        got = q_value(model, np.full((5, 1), state), probe)
        np.testing.assert_allclose(got, expected, atol=0.15)


# ---------------------------------------------------------------------------- determinism


def test_same_seed_gives_identical_parameters_and_another_seed_does_not() -> None:
    config = dataclasses.replace(CONFIG, steps=300)  # the same compiled chunk, run once
    data = bandit_data()
    first, again, other = (train_cql(*data, config, seed=s) for s in (7, 7, 8))
    pairs = list(zip(_leaves(first), _leaves(again), strict=True))
    assert all(np.array_equal(a, b) for a, b in pairs)
    for key in (*HISTORY_KEYS, "step"):
        np.testing.assert_array_equal(first.history[key], again.history[key])
    np.testing.assert_array_equal(first.history["step"], [300])
    for name in ("actor", "critic", "target_critic", "log_temperature"):
        a_leaves = jax.tree.leaves(first.params[name])
        b_leaves = jax.tree.leaves(other.params[name])
        assert not any(np.array_equal(a, b) for a, b in zip(a_leaves, b_leaves, strict=True))


def test_history_has_one_entry_per_chunk(bandit_model, narrow_models) -> None:
    np.testing.assert_array_equal(bandit_model.history["step"], [300, 600, 900])
    assert set(bandit_model.history) == {*HISTORY_KEYS, "step"}
    cql, plain = narrow_models
    assert (np.asarray(cql.history["cql_alpha"]) > 0).all()  # alpha' cql_alpha, adapting
    np.testing.assert_array_equal(plain.history["cql_alpha"], 0.0)  # cql_alpha = 0: no penalty


# ---------------------------------------------------------------------------- Lagrange


@pytest.mark.parametrize(("gap", "direction"), [(-5.0, 1), (20.0, -1)])
def test_lagrange_multiplier_moves_towards_the_target_gap(gap: float, direction: int) -> None:
    """Dual ascent: while the penalty stays above the gap, log alpha' rises at every update
    (Adam steps by about the rate each time), while it stays below, it falls; the penalty
    weight alpha' cql_alpha follows. The gap is a traced setting: the same compiled chunk."""
    config = dataclasses.replace(CONFIG, steps=300, target_action_gap=gap)
    model = train_cql(*narrow_data(2), config, seed=0)
    penalty = np.asarray(model.history["cql_penalty"])
    assert ((penalty > gap) if direction > 0 else (penalty < gap)).all(), penalty  # premise
    log_alpha_prime = float(model.params["log_alpha_prime"])
    # 300 Adam steps of about the rate 1e-3 each, all in one direction, from CORL's log 1
    assert direction * (log_alpha_prime - 1.0) > 0.15, log_alpha_prime
    weight = float(model.history["cql_alpha"][0])
    assert direction * (weight - math.e * CONFIG.cql_alpha) > 0, weight  # alpha' started at e


# ---------------------------------------------------------------------------- checkpoints


def test_checkpoint_round_trip(bandit_model, tmp_path) -> None:
    path = tmp_path / "cql.msgpack"
    save_cql(path, bandit_model, {"dataset": "bandit"})
    loaded = load_cql(path)
    states = np.random.default_rng(6).uniform(-1, 1, (7, 1))
    np.testing.assert_array_equal(act(loaded, states), act(bandit_model, states))
    probe = np.full((7, 1), 0.3)
    for target in (False, True):
        np.testing.assert_array_equal(
            q_value(loaded, states, probe, target=target),
            q_value(bandit_model, states, probe, target=target),
        )
    assert loaded.config == bandit_model.config
    for a, b in zip(_leaves(loaded), _leaves(bandit_model), strict=True):
        np.testing.assert_array_equal(a, b)
    for key in (*HISTORY_KEYS, "step"):
        np.testing.assert_array_equal(loaded.history[key], bandit_model.history[key])
    assert read_cql_metadata(path) == {"dataset": "bandit"}


def test_truncated_or_foreign_checkpoints_raise_data_error(bandit_model, tmp_path) -> None:
    path = tmp_path / "cql.msgpack"
    save_cql(path, bandit_model)
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(DataError):
        load_cql(path)
    foreign = tmp_path / "other.msgpack"
    save_checkpoint(foreign, {"w": np.zeros(3, np.float32)}, {"kind": "superb-iql-v1"})
    with pytest.raises(DataError):
        load_cql(foreign)


# ---------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    "bad",
    [
        {"actor_hidden": (0, 4)},
        {"critic_hidden": "256"},
        {"actor_learning_rate": 0.0},
        {"critic_learning_rate": -1e-3},
        {"batch_size": 0},
        {"steps": 1.5},
        {"chunk_steps": 0},
        {"discount": 1.0},
        {"discount": -0.1},
        {"tau": 0.0},
        {"cql_alpha": -1.0},
        {"cql_alpha": float("nan")},
        {"cql_n_actions": 0},
        {"cql_temperature": 0.0},
        {"lagrange": 1},
        {"target_action_gap": float("inf")},
        {"backup": "mean"},
        {"backup_n_actions": 0},
        {"init_temperature": 0.0},
        {"normalize_observations": "yes"},
        {"log_std_min": 2.0, "log_std_max": -5.0},
    ],
)
def test_invalid_config_raises_one_line(bad: dict) -> None:
    with pytest.raises(SuperbError) as info:
        CQLConfig(**bad)
    assert "\n" not in str(info.value) and str(info.value).startswith("cql ")


def test_config_round_trips_through_json() -> None:
    config = CQLConfig(actor_hidden=(8, 4), critic_hidden=(16,), backup="single")
    assert CQLConfig(**config.to_json()) == config
    assert CQLConfig(critic_hidden=[8, 4]) == CQLConfig(critic_hidden=(8, 4))


def test_presets() -> None:
    paper = cql_preset("paper")
    assert (paper.lagrange, paper.target_action_gap, paper.cql_alpha) == (True, 0.8, 5.0)
    assert (paper.backup, paper.backup_n_actions, paper.cql_n_actions) == ("max", 10, 10)
    assert paper.critic_hidden == (256,) * 5 and paper.actor_hidden == (256,) * 3
    assert (paper.actor_learning_rate, paper.critic_learning_rate) == (1e-4, 3e-4)
    assert (paper.batch_size, paper.steps, paper.discount, paper.tau) == (256, 10**6, 0.99, 5e-3)
    gym = cql_preset("paper-locomotion")
    assert (gym.lagrange, gym.cql_alpha, gym.backup) == (False, 10.0, "single")
    assert gym.critic_hidden == (256,) * 3 and gym.actor_learning_rate == 3e-5
    quick = cql_preset("quick")
    assert quick.critic_hidden == (256, 256) and quick.steps == 50_000
    assert (quick.cql_n_actions, quick.backup_n_actions, quick.lagrange) == (4, 4, True)
    assert quick.discount == 0.99  # CORL's, not the run's label discount
    # CORL's configs/offline/cql: AntMaze normalize false, cql_clip_diff_min -200; Gym
    # normalize true, no clip
    assert (paper.normalize_observations, paper.penalty_clip_min) == (False, -200.0)
    assert (quick.normalize_observations, quick.penalty_clip_min) == (False, -200.0)
    assert (gym.normalize_observations, gym.penalty_clip_min) == (True, None)
    # CORL's configs/offline/cql/maze2d/*.yaml: as Gym's but Lagrange with gap 5
    maze = cql_preset("paper-pointmaze")
    assert (maze.lagrange, maze.target_action_gap, maze.cql_alpha) == (True, 5.0, 10.0)
    assert (maze.backup, maze.cql_n_actions, maze.actor_learning_rate) == ("single", 10, 3e-5)
    assert maze.critic_hidden == (256,) * 3 and maze.normalize_observations
    assert maze.penalty_clip_min is None and (maze.reward_scale, maze.reward_bias) == (1, -1)
    assert (paper.reward_scale, paper.reward_bias) == (10.0, -5.0)
    for name, base in (("quick-pointmaze", maze), ("quick-locomotion", gym)):
        sized = cql_preset(name)
        assert sized == dataclasses.replace(
            base, actor_hidden=quick.actor_hidden, critic_hidden=quick.critic_hidden,
            cql_n_actions=4, backup_n_actions=4, steps=50_000, chunk_steps=5000,
        )  # fmt: skip
    with pytest.raises(SuperbError, match="unknown cql preset"):
        cql_preset("fast")


def test_run_discount_resolution() -> None:
    follow = CQLConfig(discount=None)
    assert with_run_discount(follow, 0.997).discount == 0.997
    assert with_run_discount(follow, 1.0).discount == 0.99
    assert with_run_discount(CQLConfig(discount=0.95), 0.997).discount == 0.95
    with pytest.raises(SuperbError, match="discount is None"):
        train_cql(*narrow_data(), dataclasses.replace(CONFIG, discount=None), 0)


def test_invalid_training_inputs_raise_one_line() -> None:
    obs, actions, rewards, next_obs, masks = narrow_data()
    cases = [
        ("actions", (obs, 6 * actions, rewards, next_obs, masks, CONFIG)),
        ("masks", (obs, actions, rewards, next_obs, masks + 0.5, CONFIG)),
        ("rewards", (obs, actions, rewards[:-1], next_obs, masks, CONFIG)),
        ("next_observations", (obs, actions, rewards, next_obs[:-1], masks, CONFIG)),
        ("rewards", (obs, actions, np.where(np.arange(N) == 3, np.nan, rewards), next_obs,
                     masks, CONFIG)),
        ("config", (obs, actions, rewards, next_obs, masks, {"steps": 1})),
    ]  # fmt: skip
    for match, args in cases:
        with pytest.raises(SuperbError, match=match) as info:
            train_cql(*args, seed=0)
        assert "\n" not in str(info.value)
    with pytest.raises(SuperbError, match="Trajectories"):
        train_cql_on({"observations": obs}, CONFIG, 0)
    with pytest.raises(SuperbError, match="obs_dim"):
        create(CONFIG, jax.random.key(0), 0, 1)
    state = create(CONFIG, jax.random.key(0), 1, 1)  # the trainer's compiled initialisation
    assert set(state.params) == {
        "actor",
        "critic",
        "target_critic",
        "log_temperature",
        "log_alpha_prime",
    }
    batch = {"observations": jnp.zeros((4, 1))}
    with pytest.raises(SuperbError, match="config"):
        update(state, batch, {"steps": 1})
    with pytest.raises(SuperbError, match="discount"):
        update(state, batch, dataclasses.replace(CONFIG, discount=None))


def test_initialisation_is_corls() -> None:
    """CORL's init_module_weights on the AntMaze networks: critic hidden kernels orthogonal at
    gain sqrt(2) (W^T W = 2 I), the critic's output column of norm 1e-2 (orthogonal at gain
    1e-2); the actor's hidden kernels PyTorch's nn.Linear default, uniform in +-1/sqrt(fan_in)
    (standard deviation 1/sqrt(3 fan_in)), its output Xavier-uniform at gain 1e-2, in
    +-1e-2 sqrt(6 / (fan_in + fan_out)). Biases zero."""
    from superb.agents.cql import _init_params

    config = cql_preset("paper")
    params = _init_params(config, jax.random.PRNGKey(0), obs_dim=29, act_dim=8)
    q1 = params["critic"]["params"]["q1"]
    hidden = np.asarray(q1["Dense_1"]["kernel"])  # 256 x 256
    np.testing.assert_allclose(hidden.T @ hidden, 2.0 * np.eye(256), atol=1e-4)
    out = np.asarray(q1["Dense_5"]["kernel"])  # 256 x 1
    assert np.linalg.norm(out) == pytest.approx(1e-2, rel=1e-4)
    trunk = params["actor"]["params"]["trunk"]
    first = np.asarray(trunk["Dense_0"]["kernel"])  # 29 x 256
    assert np.abs(first).max() <= 1 / math.sqrt(29)
    assert first.std() == pytest.approx(1 / math.sqrt(3 * 29), rel=0.05)
    head = np.asarray(trunk["Dense_3"]["kernel"])  # 256 x 16
    assert np.abs(head).max() <= 1e-2 * math.sqrt(6 / (256 + 16))
    assert head.std() == pytest.approx(1e-2 * math.sqrt(2 / (256 + 16)), rel=0.05)
    for tree in (params["critic"], params["actor"]):
        for leaf in jax.tree.leaves(tree["params"]):
            assert leaf.ndim == 2 or not np.asarray(leaf).any()  # biases are zero
