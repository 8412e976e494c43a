"""Tests of the Decision Transformer against independent computations.

Oracles: a numpy re-implementation of the forward pass (read from the Flax parameters), the
structure of causal attention (what a prediction may and may not read), windows built by
plain Python loops from the full history, the warmup formula and Adam's closed-form first
steps, and toy datasets whose best trajectory's actions are known. Models are tiny (width
16-32, 1-2 layers, context 4-5) and runs short (at most 600 updates), so the file takes
seconds; trainings share one compiled program where they can.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from superb.agents.dt import (
    HISTORY_KEYS,
    DTConfig,
    DTModel,
    DTPolicy,
    act_window,
    create,
    dt_optimizer,
    dt_preset,
    gather_windows,
    learning_rate_schedule,
    load_dt,
    predict_actions,
    read_dt_metadata,
    save_dt,
    train_dt,
)
from superb.common.checkpoint import save_checkpoint
from superb.data import Trajectories
from superb.envs.evaluate import evaluate_policy
from superb.errors import DataError, SuperbError

# A random (untrained) model for the structural tests: two layers, two heads, context 5, a
# short timestep table (so that clipping is exercised), non-trivial normalisation and scale.
RANDOM = DTConfig(
    embed_dim=16,
    num_layers=2,
    num_heads=2,
    context=5,
    max_episode_length=8,
    reward_scale=0.5,
)
OBS, ACT = 3, 2

# The toy task: constant states, episodes of 8 steps; the best trajectories (return 1) take
# the actions SEQUENCE, the others (return 0) always -0.5.
SEQUENCE = np.array([0.6, 0.2, 0.8, 0.4, 0.7, 0.3, 0.9, 0.5])
LENGTH = SEQUENCE.size
TOY = DTConfig(
    embed_dim=32,
    num_layers=1,
    num_heads=2,
    context=4,
    max_episode_length=16,
    embedding_dropout=0.0,  # dropout off: a third of the compile time on a loaded 2-core box
    attention_dropout=0.0,
    residual_dropout=0.0,
    learning_rate=1e-3,
    warmup_steps=50,
    batch_size=32,
    steps=600,
    chunk_steps=300,
)


def _random_model(seed: int = 0) -> DTModel:
    """Every parameter drawn at random (kernels and embeddings N(0, 0.3), biases N(0, 0.2),
    LayerNorm scales 1 + N(0, 0.2)), so that every input visibly matters; the shapes come
    from ``create`` traced, not compiled."""
    shapes = jax.eval_shape(lambda: create(RANDOM, jax.random.key(0), OBS, ACT).params)
    rng = np.random.default_rng(seed)

    def draw(path: tuple, leaf: jax.ShapeDtypeStruct) -> jax.Array:
        name = path[-1].key
        noise = rng.standard_normal(leaf.shape).astype(np.float32)
        if name == "scale":
            return jnp.asarray(1.0 + 0.2 * noise)
        return jnp.asarray((0.2 if name == "bias" else 0.3) * noise)

    return DTModel(
        params=jax.tree_util.tree_map_with_path(draw, shapes),
        obs_mean=jnp.asarray([0.5, -1.0, 2.0], jnp.float32),
        obs_std=jnp.asarray([2.0, 0.5, 1.0], jnp.float32),
        history={},
        config=RANDOM,
    )


@pytest.fixture(scope="module")
def random_model() -> DTModel:
    return _random_model()


def _random_windows(rng: np.random.Generator, batch: int, length: int) -> dict[str, np.ndarray]:
    """Left-padded windows: row i has ``length - i % length`` real steps (at least one)."""
    mask = np.zeros((batch, length), bool)
    for i in range(batch):
        mask[i, i % length :] = True
    timesteps = np.cumsum(mask, axis=1) - 1 + rng.integers(0, 10, (batch, 1))
    return {
        "rtg": rng.normal(0, 2, (batch, length)).astype(np.float32),
        "states": rng.normal(0, 1, (batch, length, OBS)).astype(np.float32),
        "actions": rng.uniform(-1, 1, (batch, length, ACT)).astype(np.float32),
        "timesteps": np.where(mask, timesteps, 0),
        "mask": mask,
    }


def _predict(model: DTModel, w: dict[str, np.ndarray]) -> np.ndarray:
    return predict_actions(model, w["rtg"], w["states"], w["actions"], w["timesteps"], w["mask"])


# ---------------------------------------------------------------------------- numpy oracle


def _np_layer_norm(x: np.ndarray, p: dict) -> np.ndarray:
    mean = x.mean(-1, keepdims=True)
    var = ((x - mean) ** 2).mean(-1, keepdims=True)
    return (x - mean) / np.sqrt(var + 1e-6) * np.asarray(p["scale"]) + np.asarray(p["bias"])


def _np_dense(x: np.ndarray, p: dict) -> np.ndarray:
    return x @ np.asarray(p["kernel"], np.float64) + np.asarray(p["bias"], np.float64)


_erf = np.vectorize(math.erf)


def numpy_forward(model: DTModel, w: dict[str, np.ndarray]) -> np.ndarray:
    """DT as described in the module docstring, in float64 loops over heads and queries."""
    cfg, p = model.config, model.params["params"]
    mask = w["mask"]
    batch, length = mask.shape
    m3 = mask[..., None]
    rtg = np.where(mask, w["rtg"], 0.0) * cfg.reward_scale
    states = np.where(m3, (w["states"] - model.obs_mean) / model.obs_std, 0.0)
    actions = np.where(m3, w["actions"], 0.0)
    t = np.clip(np.where(mask, w["timesteps"], 0), 0, cfg.max_episode_length - 1)
    time = np.asarray(p["embed_time"]["embedding"], np.float64)[t]
    tokens = np.stack(
        [
            _np_dense(rtg[..., None], p["embed_return"]) + time,
            _np_dense(states, p["embed_state"]) + time,
            _np_dense(actions, p["embed_action"]) + time,
        ],
        axis=2,
    ).reshape(batch, 3 * length, -1)
    x = _np_layer_norm(tokens, p["embed_norm"])
    real = np.repeat(mask, 3, axis=1)
    n, d, heads = 3 * length, cfg.embed_dim, cfg.num_heads
    size = d // heads
    for layer in range(cfg.num_layers):
        block = p[f"block_{layer}"]
        h = _np_layer_norm(x, block["norm_attn"])
        qkv = _np_dense(h, block["attn"]["qkv"]).reshape(batch, n, 3, heads, size)
        out = np.zeros((batch, n, heads, size))
        for b in range(batch):
            for head in range(heads):
                q, k, v = (qkv[b, :, j, head] for j in range(3))
                for i in range(n):
                    keys = [j for j in range(i + 1) if real[b, j] or j == i]
                    logits = np.array([q[i] @ k[j] for j in keys]) / math.sqrt(size)
                    weights = np.exp(logits - logits.max())
                    weights /= weights.sum()
                    out[b, i, head] = weights @ v[keys]
        x = x + _np_dense(out.reshape(batch, n, d), block["attn"]["out"])
        h = _np_dense(_np_layer_norm(x, block["norm_mlp"]), block["mlp_in"])
        h = 0.5 * h * (1.0 + _erf(h / math.sqrt(2.0)))
        x = x + _np_dense(h, block["mlp_out"])
    x = _np_layer_norm(x, p["final_norm"])
    return np.tanh(_np_dense(x.reshape(batch, length, 3, d)[:, :, 1], p["action_head"]))


def test_forward_matches_a_numpy_reference(random_model: DTModel) -> None:
    rng = np.random.default_rng(1)
    w = _random_windows(rng, 4, RANDOM.context)
    w["timesteps"][0] += 20  # beyond max_episode_length: clipped to the last row
    got = _predict(random_model, w)
    np.testing.assert_allclose(got, numpy_forward(random_model, w), atol=2e-5)
    assert np.abs(got).max() > 0.2  # not a degenerate (all-zero) model


# ---------------------------------------------------------------------------- structure


def test_prediction_reads_only_the_past(random_model: DTModel) -> None:
    """The action at step t reads R_1..R_t, s_1..s_t, a_1..a_{t-1} and nothing later."""
    rng = np.random.default_rng(2)
    w = _random_windows(rng, 4, RANDOM.context)
    w["mask"][:] = True
    w["timesteps"] = np.broadcast_to(np.arange(RANDOM.context) + 3, w["mask"].shape).copy()
    base = _predict(random_model, w)
    for t in range(RANDOM.context):
        later = {key: value.copy() for key, value in w.items()}
        later["states"][:, t + 1 :] += 3.0
        later["rtg"][:, t + 1 :] -= 5.0
        later["actions"][:, t:] *= -1.0  # a_t itself comes after s_t
        later["timesteps"][:, t + 1 :] += 1
        changed = _predict(random_model, later)
        np.testing.assert_allclose(changed[:, : t + 1], base[:, : t + 1], atol=1e-6)
        if t + 1 < RANDOM.context:
            assert np.abs(changed[:, t + 1 :] - base[:, t + 1 :]).max() > 1e-3
        for key, earlier in (("states", t), ("rtg", t), ("actions", t - 1)):
            if earlier < 0:
                continue
            probe = {k: v.copy() for k, v in w.items()}
            probe[key][:, earlier] += 2.0
            moved = _predict(random_model, probe)
            assert np.abs(moved[:, t] - base[:, t]).max() > 1e-3, (key, earlier, t)


def test_padded_slots_are_never_attended(random_model: DTModel) -> None:
    rng = np.random.default_rng(3)
    k, pad = RANDOM.context, 2
    w = _random_windows(rng, 4, k)
    w["mask"][:] = np.arange(k) >= pad
    w["timesteps"] = np.where(w["mask"], w["timesteps"], 0)
    zeros = {key: np.where(_expand(w["mask"], v), v, 0).astype(v.dtype) for key, v in w.items()}
    garbage = {key: value.copy() for key, value in zeros.items()}
    garbage["states"][:, :pad] = np.nan
    garbage["rtg"][:, :pad] = 1e6
    garbage["actions"][:, :pad] = rng.normal(0, 100, garbage["actions"][:, :pad].shape)
    garbage["timesteps"][:, :pad] = rng.integers(0, 1000, (4, pad))
    with_zeros = _predict(random_model, zeros)
    np.testing.assert_array_equal(_predict(random_model, garbage)[:, pad:], with_zeros[:, pad:])
    # the oracle: the same steps as a shorter window without padding
    suffix = {key: value[:, pad:] for key, value in zeros.items()}
    np.testing.assert_allclose(with_zeros[:, pad:], _predict(random_model, suffix), atol=1e-6)
    # and the mask matters: the same garbage, declared real, changes the actions
    unmasked = {**garbage, "mask": np.ones_like(w["mask"])}
    unmasked["states"] = np.where(np.isnan(unmasked["states"]), 5.0, unmasked["states"])
    assert np.abs(_predict(random_model, unmasked)[:, pad:] - with_zeros[:, pad:]).max() > 1e-3


def _expand(mask: np.ndarray, value: np.ndarray) -> np.ndarray:
    return mask.reshape(mask.shape + (1,) * (value.ndim - 2))


def test_act_window_is_the_prediction_at_the_last_step(random_model: DTModel) -> None:
    w = _random_windows(np.random.default_rng(4), 4, RANDOM.context)
    got = act_window(random_model, w["rtg"], w["states"], w["actions"], w["timesteps"], w["mask"])
    np.testing.assert_array_equal(got, _predict(random_model, w)[:, -1])
    w["mask"][1, -1] = False
    with pytest.raises(SuperbError, match="last step"):
        act_window(random_model, w["rtg"], w["states"], w["actions"], w["timesteps"], w["mask"])


# ---------------------------------------------------------------------------- windows


def naive_window(history: dict[str, list], episode: int, k: int) -> dict[str, np.ndarray]:
    """The window of the latest step of ``episode``, from its full history, by a loop."""
    obs, targets, actions = (history[key][episode] for key in ("obs", "targets", "actions"))
    steps = len(obs)
    window = {
        "rtg": np.zeros(k, np.float32),
        "states": np.zeros((k, len(obs[0])), np.float32),
        "actions": np.zeros((k, ACT), np.float32),
        "timesteps": np.zeros(k, np.int64),
        "mask": np.zeros(k, bool),
    }
    for slot in range(k):
        t = steps - k + slot
        if t < 0:
            continue
        window["rtg"][slot] = targets[t]
        window["states"][slot] = obs[t]
        window["actions"][slot] = actions[t] if t < steps - 1 else 0.0  # current: placeholder
        window["timesteps"][slot] = t
        window["mask"][slot] = True
    return window


def test_policy_windows_match_a_naive_reference(random_model: DTModel) -> None:
    rng = np.random.default_rng(5)
    k = RANDOM.context
    policy = DTPolicy(random_model, 2)
    for _round in range(2):  # the second round checks reset()
        history: dict[str, list] = {"obs": [[], []], "targets": [[], []], "actions": [[], []]}
        for _step in range(k + 4):
            obs = rng.normal(size=(2, OBS)).astype(np.float32)
            targets = rng.normal(size=2).astype(np.float32)
            for e in range(2):
                history["obs"][e].append(obs[e])
                history["targets"][e].append(targets[e])
            actions = policy(obs, targets)
            naive = [naive_window(history, e, k) for e in range(2)]
            stacked = {key: np.stack([n[key] for n in naive]) for key in naive[0]}
            for key, value in stacked.items():
                np.testing.assert_array_equal(policy.last_window[key], value, err_msg=key)
            expected = act_window(random_model, **stacked)
            np.testing.assert_array_equal(actions, expected)
            for e in range(2):
                history["actions"][e].append(actions[e])
        policy.reset()
        assert policy.last_window is None


def test_training_windows_match_a_naive_reference() -> None:
    lengths = [3, 7, 1, 5]
    n, k = sum(lengths), 4
    starts = np.concatenate([[0], np.cumsum(lengths)])
    episode_start = np.repeat(starts[:-1], lengths)
    rng = np.random.default_rng(6)
    data = {
        "returns": jnp.asarray(rng.normal(size=n), jnp.float32),
        "observations": jnp.asarray(rng.normal(size=(n, 2)), jnp.float32),
        "actions": jnp.asarray(rng.uniform(-1, 1, (n, 3)), jnp.float32),
        "episode_start": jnp.asarray(episode_start),
    }
    got = jax.tree.map(np.asarray, gather_windows(data, jnp.arange(n), k))
    for end in range(n):
        first = episode_start[end]
        for slot in range(k):
            step = end - k + 1 + slot
            real = step >= first
            assert got["mask"][end, slot] == real
            expect = lambda key, s=step, r=real: np.asarray(data[key])[s] * r  # noqa: E731
            np.testing.assert_array_equal(got["returns"][end, slot], expect("returns"))
            np.testing.assert_array_equal(got["states"][end, slot], expect("observations"))
            np.testing.assert_array_equal(got["actions"][end, slot], expect("actions"))
            assert got["timesteps"][end, slot] == (step - first if real else 0)


# ---------------------------------------------------------------------------- learning


def _toy_data() -> tuple[Trajectories, np.ndarray]:
    """Two best episodes (actions SEQUENCE, return 1) and two others (-0.5, return 0), all in
    one constant state: only the timestep, the actions so far and the return tell them apart."""
    kinds = [1, 0, 1, 0]
    actions = np.concatenate([SEQUENCE if kind else np.full(LENGTH, -0.5) for kind in kinds])
    rewards = np.zeros(actions.size)
    rewards[np.arange(1, len(kinds) + 1) * LENGTH - 1] = kinds
    rtg = np.repeat(np.asarray(kinds, np.float64), LENGTH)  # the return after every step
    data = Trajectories.from_arrays(
        observations=np.full((actions.size, 1), 0.3),
        actions=actions[:, None],
        rewards=rewards,
        episode_starts=np.arange(0, actions.size + 1, LENGTH),
    )
    return data, rtg


@pytest.fixture(scope="module")
def toy_model() -> DTModel:
    return train_dt(*_toy_data(), TOY, seed=0)


def test_conditioning_on_the_return_selects_the_behaviour(toy_model: DTModel) -> None:
    """Teacher-forced windows of both kinds at every step: each return gives its kind's
    actions (the same states, so only the return tells them apart at the first step)."""
    k = TOY.context
    behaviours = np.stack([SEQUENCE, np.full(LENGTH, -0.5)])  # returns 1 and 0
    for t in range(LENGTH):
        slots = np.arange(t - k + 1, t + 1)
        mask = np.broadcast_to(slots >= 0, (2, k))
        steps = np.maximum(slots, 0)
        window = {
            "rtg": np.where(mask, [[1.0], [0.0]], 0.0),
            "states": np.full((2, k, 1), 0.3),
            "actions": np.where(mask, behaviours[:, steps], 0.0)[..., None],
            "timesteps": np.broadcast_to(steps, (2, k)),
            "mask": mask,
        }
        got = act_window(toy_model, **window)[:, 0]
        np.testing.assert_allclose(got, behaviours[:, t], atol=0.05, err_msg=f"step {t}")


def test_policy_rollout_reproduces_the_best_trajectory(toy_model: DTModel) -> None:
    """Closed loop, step by step through DTPolicy: return 1 replays SEQUENCE, 0 gives -0.5."""
    policy = DTPolicy(toy_model, 2)
    actions = np.stack([policy(np.full((2, 1), 0.3), np.array([1.0, 0.0])) for _ in SEQUENCE])
    np.testing.assert_allclose(actions[:, 0, 0], SEQUENCE, atol=0.05)
    np.testing.assert_allclose(actions[:, 1, 0], -0.5, atol=0.05)
    # the history reports the chunks, and the loss fell
    np.testing.assert_array_equal(toy_model.history["step"], [300, 600])
    assert toy_model.history["loss"][-1] < 0.1 * toy_model.history["loss"][0]


class _ToyEnv:
    """The toy task as an environment: constant state, reward 1 after LENGTH steps if the
    actions were SEQUENCE (within 0.1), else 0; records the actions it was given."""

    def __init__(self) -> None:
        self.unwrapped = self
        self.actions: list[float] = []

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict]:
        self.actions = []
        return np.full(1, 0.3, np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        self.actions.append(float(np.asarray(action).reshape(-1)[0]))
        done = len(self.actions) == LENGTH
        good = done and np.allclose(self.actions, SEQUENCE, atol=0.1)
        return np.full(1, 0.3, np.float32), float(good), done, False, {}

    def close(self) -> None:
        pass


class _StaticTargets:
    """g0 = 1, then g <- g - r (the static rule with gamma = 1); keeps the steps it is told."""

    def __init__(self) -> None:
        self.steps: list[list[int]] = []

    def initial(self, observations: np.ndarray, steps: np.ndarray | None = None) -> np.ndarray:
        self.steps.append(list(np.asarray(steps)))
        return np.ones(observations.shape[0])

    def update(
        self,
        targets: np.ndarray,
        observations: np.ndarray,
        rewards: np.ndarray,
        steps: np.ndarray | None = None,
    ) -> np.ndarray:
        self.steps.append(list(np.asarray(steps)))
        return targets - rewards


def test_policy_runs_in_the_lockstep_evaluator(toy_model: DTModel) -> None:
    envs: list[_ToyEnv] = []

    def make_env(seed: int) -> _ToyEnv:
        envs.append(_ToyEnv())
        return envs[-1]

    targets = _StaticTargets()
    results = evaluate_policy(DTPolicy(toy_model, 2), targets, make_env, episodes=2)
    np.testing.assert_array_equal(results.returns, [1.0, 1.0])
    np.testing.assert_array_equal(results.lengths, [LENGTH, LENGTH])
    # the rule is told each state's step in its episode: 0 at the reset, then 1, 2, ...
    assert targets.steps == [[t, t] for t in range(LENGTH + 1)]
    for env in envs:
        np.testing.assert_allclose(env.actions, SEQUENCE, atol=0.05)


# ---------------------------------------------------------------------------- optimiser


def test_warmup_schedule_follows_the_formula() -> None:
    config = DTConfig(learning_rate=2e-3, warmup_steps=5, weight_decay=1e-4)
    schedule = learning_rate_schedule(config)
    for t in (0, 1, 3, 4, 5, 17):
        assert float(schedule(t)) == pytest.approx(2e-3 * min((t + 1) / 5, 1.0), rel=1e-6)
    assert float(learning_rate_schedule(DTConfig(warmup_steps=0))(0)) == pytest.approx(1e-4)
    # the optimiser uses it: Adam's step for a constant gradient at zero parameters (no
    # weight-decay term) has magnitude exactly the learning rate
    optimizer = dt_optimizer(config)
    step = jax.jit(optimizer.update)
    params = {"w": jnp.zeros(4)}
    grads = {"w": jnp.asarray([0.1, -0.02, 0.03, -0.04])}  # global norm < 0.25: not clipped
    state = optimizer.init(params)
    for t in range(8):
        updates, state = step(grads, state, params)
        expected = 2e-3 * min((t + 1) / 5, 1.0) * -np.sign(np.asarray(grads["w"]))
        np.testing.assert_allclose(np.asarray(updates["w"]), expected, rtol=1e-4)


def test_trained_history_reports_the_schedule(toy_model: DTModel) -> None:
    steps = np.arange(TOY.steps)
    rates = TOY.learning_rate * np.minimum((steps + 1) / TOY.warmup_steps, 1.0)
    chunk_means = rates.reshape(2, TOY.chunk_steps).mean(axis=1)
    np.testing.assert_allclose(toy_model.history["learning_rate"], chunk_means, rtol=1e-5)
    assert set(toy_model.history) == {*HISTORY_KEYS, "step"}


@pytest.mark.parametrize("norm", [10.0, 0.1])
def test_gradients_are_clipped_to_the_global_norm(norm: float) -> None:
    """Adam's first moment after one step is (1 - beta1) times the clipped gradient."""
    optimizer = dt_optimizer(DTConfig())  # clip 0.25
    params = {"a": jnp.zeros(3), "b": jnp.zeros((2, 2))}
    rng = np.random.default_rng(7)
    raw = {key: rng.normal(size=value.shape) for key, value in params.items()}
    total = math.sqrt(sum(float(np.sum(v**2)) for v in raw.values()))
    grads = {key: jnp.asarray(v * norm / total, jnp.float32) for key, v in raw.items()}
    _, state = jax.jit(optimizer.update)(grads, optimizer.init(params), params)
    mu = optax.tree_utils.tree_get(state, "mu")
    factor = min(1.0, 0.25 / norm)
    for key in params:
        np.testing.assert_allclose(mu[key], 0.1 * factor * np.asarray(grads[key]), rtol=1e-5)


# ---------------------------------------------------------------------------- determinism


def _leaves(model: DTModel) -> list[np.ndarray]:
    return [np.asarray(x) for x in jax.tree.leaves(model.params)]


def test_same_seed_gives_identical_parameters_and_another_seed_does_not() -> None:
    data, rtg = _toy_data()
    config = dataclasses.replace(TOY, steps=300)
    first, again, other = (train_dt(data, rtg, config, seed=s) for s in (3, 3, 4))
    assert all(np.array_equal(a, b) for a, b in zip(_leaves(first), _leaves(again), strict=True))
    for key in (*HISTORY_KEYS, "step"):
        np.testing.assert_array_equal(first.history[key], again.history[key])
    assert not any(
        np.array_equal(a, b) for a, b in zip(_leaves(first), _leaves(other), strict=True)
    )


# ---------------------------------------------------------------------------- checkpoints


def test_checkpoint_round_trip(toy_model: DTModel, tmp_path) -> None:
    path = tmp_path / "dt.msgpack"
    save_dt(path, toy_model, {"dataset": "toy"})
    loaded = load_dt(path)
    assert loaded.config == toy_model.config
    for key in (*HISTORY_KEYS, "step"):
        np.testing.assert_array_equal(loaded.history[key], toy_model.history[key])
    np.testing.assert_array_equal(loaded.obs_mean, toy_model.obs_mean)
    original, restored = DTPolicy(toy_model, 2), DTPolicy(loaded, 2)
    obs = np.random.default_rng(8).normal(size=(LENGTH, 2, 1))
    for step in obs:
        np.testing.assert_array_equal(restored(step, [1.0, 0.0]), original(step, [1.0, 0.0]))
    assert read_dt_metadata(path) == {"dataset": "toy"}


def test_truncated_or_foreign_checkpoints_raise_data_error(toy_model: DTModel, tmp_path) -> None:
    path = tmp_path / "dt.msgpack"
    save_dt(path, toy_model)
    raw = path.read_bytes()
    path.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(DataError):
        load_dt(path)
    foreign = tmp_path / "other.msgpack"
    save_checkpoint(foreign, {"w": np.zeros(3, np.float32)}, {"kind": "superb-iql-v1"})
    with pytest.raises(DataError, match="superb-dt-v1"):
        load_dt(foreign)


# ---------------------------------------------------------------------------- validation


def _one_line(error: pytest.ExceptionInfo) -> None:
    assert "\n" not in str(error.value) and str(error.value)


@pytest.mark.parametrize(
    "bad",
    [
        {"embed_dim": 0},
        {"embed_dim": 30, "num_heads": 4},
        {"num_layers": 1.5},
        {"context": 0},
        {"max_episode_length": True},
        {"embedding_dropout": 1.0},
        {"attention_dropout": -0.1},
        {"residual_dropout": float("nan")},
        {"learning_rate": 0.0},
        {"warmup_steps": -1},
        {"weight_decay": -1e-4},
        {"betas": (0.9,)},
        {"betas": (0.9, 1.0)},
        {"clip_grad_norm": 0.0},
        {"batch_size": 0},
        {"steps": 0},
        {"chunk_steps": 0},
        {"reward_scale": 0.0},
        {"reward_scale": float("inf")},
        {"normalize_observations": 1},
    ],
)
def test_invalid_config_raises_one_line(bad: dict) -> None:
    with pytest.raises(SuperbError) as error:
        DTConfig(**bad)
    _one_line(error)


def test_config_round_trips_through_json_and_presets() -> None:
    config = DTConfig(embed_dim=32, betas=(0.8, 0.99))
    assert DTConfig(**config.to_json()) == config
    assert DTConfig(betas=[0.8, 0.99]) == DTConfig(betas=(0.8, 0.99))
    antmaze = dt_preset("paper-antmaze")
    assert (antmaze.batch_size, antmaze.learning_rate, antmaze.reward_scale) == (64, 1e-4, 1.0)
    assert (antmaze.embed_dim, antmaze.num_layers, antmaze.num_heads, antmaze.context) == (
        128,
        3,
        1,
        20,
    )
    assert (antmaze.steps, antmaze.warmup_steps, antmaze.clip_grad_norm) == (100_000, 10_000, 0.25)
    assert (antmaze.weight_decay, antmaze.betas, antmaze.max_episode_length) == (
        1e-4,
        (0.9, 0.999),
        1000,
    )
    assert antmaze.embedding_dropout == antmaze.attention_dropout == antmaze.residual_dropout
    assert antmaze.residual_dropout == 0.1
    locomotion = dt_preset("paper-locomotion")
    assert (locomotion.batch_size, locomotion.learning_rate) == (4096, 8e-4)
    assert locomotion.reward_scale == 1e-3
    quick = dt_preset("quick")
    assert quick.steps < antmaze.steps and quick.embed_dim <= 128 and quick.batch_size == 64
    with pytest.raises(SuperbError) as error:
        dt_preset("fast")
    _one_line(error)


def test_invalid_training_inputs_raise_one_line() -> None:
    data, rtg = _toy_data()
    doubled = Trajectories.from_arrays(
        observations=data.observations,
        actions=2 * data.actions,
        rewards=data.rewards,
        episode_starts=data.episode_starts,
    )
    cases = [
        ((doubled, rtg, TOY, 0), "actions"),
        ((data, rtg[:-1], TOY, 0), "returns_to_go"),
        ((data, np.where(np.arange(rtg.size) == 3, np.nan, rtg), TOY, 0), "returns_to_go"),
        ((data, rtg, {"steps": 1}, 0), "config"),
        ((data.observations, rtg, TOY, 0), "Trajectories"),
        ((data, rtg, TOY, 1.5), "seed"),
    ]
    for args, word in cases:
        with pytest.raises(SuperbError, match=word) as error:
            train_dt(*args)
        _one_line(error)


def test_invalid_inference_inputs_raise_one_line(random_model: DTModel) -> None:
    policy = DTPolicy(random_model, 2)
    w = _random_windows(np.random.default_rng(9), 2, RANDOM.context)
    too_long = _random_windows(np.random.default_rng(9), 2, RANDOM.context + 1)
    calls = [
        lambda: policy(np.zeros((3, OBS)), np.zeros(3)),
        lambda: policy(np.zeros((2, OBS)), None),
        lambda: policy(np.zeros((2, OBS)), np.zeros(3)),
        lambda: policy(np.full((2, OBS), np.nan), np.zeros(2)),
        lambda: DTPolicy(random_model, 0),
        lambda: predict_actions(random_model, **{**w, "states": w["states"][..., :2]}),
        lambda: predict_actions(random_model, **{**w, "timesteps": w["timesteps"] + 0.5}),
        lambda: predict_actions(random_model, **too_long),
    ]
    for call in calls:
        with pytest.raises(SuperbError) as error:
            call()
        _one_line(error)
    # a failed call leaves the windows untouched
    assert policy.last_window is None


# ---------------------------------------------------------------------------- target matching


def test_match_rule_finds_the_return_that_makes_the_dt_repeat_the_best_episodes(
    toy_model: DTModel,
) -> None:
    """The toy's best episodes (SEQUENCE) were labelled with return 1 and the others (-0.5)
    with 0: the start target at which the DT, teacher-forced on the best episodes' openings,
    predicts their actions best must be near 1, and the error at 0 is the other behaviour's."""
    from superb.core.targets import TargetRule
    from superb.pipeline.dt_match import (
        best_episode_windows,
        candidate_targets,
        match_start_target,
    )

    data, rtg = _toy_data()
    windows = best_episode_windows(
        data.observations, data.actions, data.rewards, data.episode_starts, 2, TOY.context
    )
    np.testing.assert_array_equal(windows.returns, [1.0, 1.0])  # the two best episodes
    candidates = candidate_targets(rtg, points=9)  # 0, 0.25, ..., 2
    found = match_start_target(toy_model, windows, TargetRule("static"), candidates)
    assert 0.75 <= found.target <= 1.25, found
    _, every_at_zero, size_at_zero = found.errors[0]
    opening = SEQUENCE[: TOY.context]
    # at 0 the DT acts as the -0.5 episodes: its error is theirs against the best ones'
    assert every_at_zero == pytest.approx(((opening + 0.5) ** 2).mean(), rel=0.2)
    assert size_at_zero == pytest.approx(0.5, abs=0.05)
    assert min(every for _, every, _ in found.errors) < 0.01
    # under a feasible range the candidates past it collapse onto its bound
    bounded = match_start_target(toy_model, windows, TargetRule("static", high=1.0), candidates)
    np.testing.assert_array_equal(bounded.candidates, [0.0, 0.25, 0.5, 0.75, 1.0])
    assert bounded.errors == found.errors[:5]
