"""Tests for the ensemble quantile regression network (superb.core.qrn).

Oracles are independent of the code under test: python transcriptions of formulas,
``statistics.NormalDist`` for normal quantiles, bisection on a mixture CDF, numerical
integration for the Huber-quantile minimiser, and hand-built linear models.
"""

from __future__ import annotations

import dataclasses
import math
from statistics import NormalDist

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import superb.core.qrn as qrn
from superb.common.checkpoint import load_checkpoint, save_checkpoint
from superb.core.qrn import (
    QRNConfig,
    QRNModel,
    aggregate_top_k,
    huber_quantile_loss,
    load_qrn,
    load_qrn_with_metadata,
    predict_quantiles,
    propose_labels,
    quantile_midpoints,
    save_qrn,
    train_qrn,
)
from superb.errors import DataError, SuperbError

TINY = QRNConfig(members=2, hidden=(32, 32), num_quantiles=8, batch_size=64, epochs=2)


def _leaves(model: QRNModel) -> list[np.ndarray]:
    return [np.asarray(leaf) for leaf in jax.tree.leaves(model.params)]


@pytest.fixture(scope="module")
def tiny_data() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(7)
    obs = rng.normal(size=(500, 4))
    labels = obs @ np.array([1.0, -2.0, 0.5, 0.0]) + rng.normal(size=500)
    return obs, labels


@pytest.fixture(scope="module")
def tiny_model(tiny_data: tuple[np.ndarray, np.ndarray]) -> QRNModel:
    return train_qrn(*tiny_data, TINY, seed=0)


# ----------------------------------------------------------------------------- config


def test_config_defaults_are_the_paper_values() -> None:
    config = QRNConfig()
    assert (config.members, config.hidden, config.num_quantiles) == (5, (512, 512, 512), 20)
    assert (config.kappa, config.learning_rate, config.batch_size, config.epochs) == (
        1.0,
        1e-3,
        1024,
        5,
    )


@pytest.mark.parametrize(
    "field, value",
    [
        ("members", 0),
        ("members", 2.0),
        ("hidden", (64, 0)),
        ("num_quantiles", 0),
        ("kappa", 0.0),
        ("kappa", math.inf),
        ("learning_rate", -1e-3),
        ("weight_decay", -1.0),
        ("batch_size", 0),
        ("epochs", -1),
        ("predict_batch_size", 0),
        ("clip_low", math.nan),
    ],
)
def test_config_rejects_bad_values(field: str, value: object) -> None:
    with pytest.raises(SuperbError, match=field):
        QRNConfig(**{field: value})


def test_config_rejects_inverted_clip_range() -> None:
    with pytest.raises(SuperbError, match="clip_low"):
        QRNConfig(clip_low=1.0, clip_high=0.0)


def test_config_json_round_trip() -> None:
    config = QRNConfig(hidden=(3, 4), clip_low=-2.0, clip_high=0.0)
    assert QRNConfig.from_json(config.to_json()) == config


# ----------------------------------------------------------------------------- loss


def test_quantile_midpoints() -> None:
    np.testing.assert_allclose(quantile_midpoints(20), [(2 * i - 1) / 40 for i in range(1, 21)])


def _python_huber_quantile_loss(preds: np.ndarray, targets: np.ndarray, kappa: float) -> float:
    """Dabney et al. (2018), eq. for rho^kappa_tau, summed over quantiles, mean over batch."""
    batch, q = preds.shape
    total = 0.0
    for b in range(batch):
        for i in range(q):
            tau = (2 * (i + 1) - 1) / (2 * q)
            u = float(targets[b]) - float(preds[b, i])
            huber = 0.5 * u * u if abs(u) <= kappa else kappa * (abs(u) - 0.5 * kappa)
            total += abs(tau - (1.0 if u < 0 else 0.0)) * huber / kappa
    return total / batch


@pytest.mark.parametrize("kappa", [0.3, 1.0, 2.5])
def test_huber_quantile_loss_matches_python_transcription(kappa: float) -> None:
    rng = np.random.default_rng(int(kappa * 10))
    preds = rng.normal(scale=3.0, size=(16, 7)).astype(np.float32)
    targets = rng.normal(scale=3.0, size=16).astype(np.float32)
    u = targets[:, None] - preds
    assert (np.abs(u) < kappa).any() and (np.abs(u) > kappa).any()
    assert (u < 0).any() and (u > 0).any()
    got = float(huber_quantile_loss(jnp.asarray(preds), jnp.asarray(targets), kappa))
    assert got == pytest.approx(_python_huber_quantile_loss(preds, targets, kappa), rel=1e-5)


def test_huber_quantile_loss_hand_values() -> None:
    # Q = 2: tau = 0.25, 0.75. Target 3, predictions 0 and 3.5, kappa 1.
    # tau 0.25, u = 3: 0.25 * (3 - 0.5) = 0.625 ; tau 0.75, u = -0.5: |0.75 - 1| * 0.125
    loss = huber_quantile_loss(jnp.array([[0.0, 3.5]]), jnp.array([3.0]), 1.0)
    assert float(loss) == pytest.approx(0.625 + 0.03125)
    # kappa 2 divides by kappa: 0.25 * 2 * (3 - 1) / 2 + 0.25 * 0.125 / 2
    loss = huber_quantile_loss(jnp.array([[0.0, 3.5]]), jnp.array([3.0]), 2.0)
    assert float(loss) == pytest.approx(0.5 + 0.015625)


# ----------------------------------------------------------------------------- aggregation


def _python_aggregate_top_k(quantiles: np.ndarray, aggregate: str, top_k: int) -> np.ndarray:
    out = []
    for state in quantiles:
        members = [sorted(float(v) for v in member) for member in state]
        combine = min if aggregate == "min" else (lambda xs: sum(xs) / len(xs))
        levels = [combine([m[i] for m in members]) for i in range(len(members[0]))]
        out.append(sum(levels[-top_k:]) / top_k)
    return np.array(out)


@pytest.mark.parametrize("aggregate", ["mean", "min"])
@pytest.mark.parametrize("top_k", [1, 5, 20])
def test_aggregate_top_k_matches_python(aggregate: str, top_k: int) -> None:
    rng = np.random.default_rng(top_k)
    quantiles = rng.normal(size=(13, 3, 20))  # unsorted: crossing quantiles on purpose
    got = aggregate_top_k(quantiles, aggregate, top_k)
    assert got.dtype == np.float64 and got.shape == (13,)
    np.testing.assert_allclose(got, _python_aggregate_top_k(quantiles, aggregate, top_k))


def test_aggregate_top_k_hand_example() -> None:
    # member A sorted: 1 2 3 ; member B (crossed) sorted: 0 4 6
    q = np.array([[[3.0, 1.0, 2.0], [6.0, 0.0, 4.0]]])
    assert aggregate_top_k(q, "mean", 2)[0] == pytest.approx(((2 + 4) / 2 + (3 + 6) / 2) / 2)
    assert aggregate_top_k(q, "min", 2)[0] == pytest.approx((2 + 3) / 2)


def test_aggregate_top_k_rejects_bad_arguments() -> None:
    q = np.zeros((2, 3, 4))
    with pytest.raises(SuperbError, match="aggregate"):
        aggregate_top_k(q, "median", 2)
    with pytest.raises(SuperbError, match="top_k"):
        aggregate_top_k(q, "mean", 5)
    with pytest.raises(SuperbError, match="top_k"):
        aggregate_top_k(q, "mean", 0)


# ----------------------------------------------------------------------------- prediction


def _linear_model(predict_batch_size: int = 65536) -> QRNModel:
    """A hand-built ensemble with no hidden layer: quantile_j = x_n . w[m, :, j] + b[m, j]."""
    rng = np.random.default_rng(3)
    w = rng.normal(size=(3, 2, 4)).astype(np.float32)
    b = rng.normal(size=(3, 4)).astype(np.float32)
    config = QRNConfig(members=3, hidden=(), num_quantiles=4, predict_batch_size=predict_batch_size)
    return QRNModel(
        params=({"w": jnp.asarray(w), "b": jnp.asarray(b)},),
        obs_mean=np.array([1.0, -2.0]),
        obs_std=np.array([2.0, 0.5]),
        target_mean=np.asarray(10.0),
        target_std=np.asarray(3.0),
        config=config,
    )


def _linear_oracle(model: QRNModel, obs: np.ndarray) -> np.ndarray:
    w = np.asarray(model.params[0]["w"], dtype=np.float64)
    b = np.asarray(model.params[0]["b"], dtype=np.float64)
    x = (obs - np.array([1.0, -2.0])) / np.array([2.0, 0.5])
    return (np.einsum("nd,mdq->nmq", x, w) + b[None]) * 3.0 + 10.0


def test_predict_quantiles_normalises_and_denormalises() -> None:
    model = _linear_model()
    obs = np.random.default_rng(0).normal(size=(37, 2))
    got = predict_quantiles(model, obs)
    assert got.shape == (37, 3, 4) and got.dtype == np.float64
    np.testing.assert_allclose(got, _linear_oracle(model, obs), rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("chunk", [1, 7, 16, 100])
def test_predict_quantiles_chunking_matches_one_chunk(chunk: int) -> None:
    obs = np.random.default_rng(1).normal(size=(50, 2))
    whole = predict_quantiles(_linear_model(), obs)
    chunked = predict_quantiles(_linear_model(predict_batch_size=chunk), obs)
    # different chunk shapes run different float32 GEMM kernels: equal to float32 rounding
    np.testing.assert_allclose(chunked, whole, rtol=1e-6, atol=1e-5)
    labels = propose_labels(_linear_model(predict_batch_size=chunk), obs, top_k=2)
    np.testing.assert_allclose(labels, _python_aggregate_top_k(whole, "mean", 2), rtol=1e-6)


def test_large_chunks_are_computed_in_sub_blocks_correctly(monkeypatch: pytest.MonkeyPatch) -> None:
    """Chunks above qrn.SUB_BLOCK rows run as a lax.map over sub-blocks: same values."""
    obs = np.random.default_rng(6).normal(size=(2 * qrn.SUB_BLOCK + 77, 2))
    model = _linear_model(predict_batch_size=2 * qrn.SUB_BLOCK)
    oracle = _linear_oracle(model, obs)
    np.testing.assert_allclose(predict_quantiles(model, obs), oracle, rtol=1e-5, atol=1e-5)
    expected = _python_aggregate_top_k(oracle[:300], "mean", 3)
    for on_host in (True, False):
        monkeypatch.setattr(qrn, "_aggregate_on_host", lambda on_host=on_host: on_host)
        got = propose_labels(model, obs, top_k=3)[:300]
        np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-5)


def test_predict_chunking_of_a_trained_model(
    tiny_model: QRNModel, tiny_data: tuple[np.ndarray, np.ndarray]
) -> None:
    obs = tiny_data[0][:123]
    small = dataclasses.replace(tiny_model, config=dataclasses.replace(TINY, predict_batch_size=10))
    np.testing.assert_allclose(
        predict_quantiles(small, obs), predict_quantiles(tiny_model, obs), rtol=1e-5, atol=1e-6
    )


def test_predict_handles_no_states_and_rejects_wrong_shapes() -> None:
    model = _linear_model()
    assert predict_quantiles(model, np.zeros((0, 2))).shape == (0, 3, 4)
    assert propose_labels(model, np.zeros((0, 2)), top_k=2).shape == (0,)
    with pytest.raises(SuperbError, match="top_k"):
        propose_labels(model, np.zeros((0, 2)), top_k=5)
    with pytest.raises(SuperbError, match="shape"):
        predict_quantiles(model, np.zeros((5, 3)))
    with pytest.raises(SuperbError, match="aggregate"):
        propose_labels(model, np.zeros((5, 2)), aggregate="max")


def test_propose_labels_is_float64_aggregate_of_quantiles(tiny_model: QRNModel) -> None:
    obs = np.random.default_rng(2).normal(size=(20, 4))
    quantiles = predict_quantiles(tiny_model, obs)
    for aggregate in ("mean", "min"):
        got = propose_labels(tiny_model, obs, aggregate=aggregate, top_k=3)
        assert got.dtype == np.float64
        np.testing.assert_allclose(got, _python_aggregate_top_k(quantiles, aggregate, 3))


def test_device_and_host_aggregation_agree(
    monkeypatch: pytest.MonkeyPatch, tiny_model: QRNModel
) -> None:
    """propose_labels aggregates in numpy on CPU and in XLA elsewhere: both paths agree."""
    obs = np.random.default_rng(5).normal(size=(33, 4))
    oracle = _python_aggregate_top_k(predict_quantiles(tiny_model, obs), "min", 4)
    for on_host in (True, False):
        monkeypatch.setattr(qrn, "_aggregate_on_host", lambda on_host=on_host: on_host)
        got = propose_labels(tiny_model, obs, aggregate="min", top_k=4)
        np.testing.assert_allclose(got, oracle, rtol=1e-5, atol=1e-5)


# ----------------------------------------------------------------------------- learning

TAUS = quantile_midpoints(20)
CLUSTER_SCALES = np.array([1.0, 0.5, 0.3])  # std of each cluster's (component) distribution


def _mixture_quantile(tau: float) -> float:
    """Quantile of 0.5 N(-2, 0.3) + 0.5 N(4, 0.3) by bisection on its CDF."""
    a, b = NormalDist(-2.0, 0.3), NormalDist(4.0, 0.3)
    lo, hi = -10.0, 10.0
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if 0.5 * a.cdf(mid) + 0.5 * b.cdf(mid) < tau else (lo, mid)
    return 0.5 * (lo + hi)


def _cluster_data(seed: int, per_cluster: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """Three one-hot states with returns N(-5, 1), N(3, 0.5), 0.5 N(-2, 0.3) + 0.5 N(4, 0.3).

    The mixture is stratified (exactly half its samples from each mode): with a random split
    the sample's 0.475/0.525 quantiles land in the wrong mode whenever the split is off by
    more than 2.5%, a sampling event, not a model error.
    """
    rng = np.random.default_rng(seed)
    half = per_cluster // 2
    labels = np.concatenate(
        [
            rng.normal(-5.0, 1.0, per_cluster),
            rng.normal(3.0, 0.5, per_cluster),
            rng.normal(-2.0, 0.3, half),
            rng.normal(4.0, 0.3, per_cluster - half),
        ]
    )
    return np.eye(3)[np.repeat([0, 1, 2], per_cluster)], labels


def _true_quantiles() -> np.ndarray:
    return np.array(
        [
            [NormalDist(-5.0, 1.0).inv_cdf(t) for t in TAUS],
            [NormalDist(3.0, 0.5).inv_cdf(t) for t in TAUS],
            [_mixture_quantile(t) for t in TAUS],
        ]
    )


# Small kappa makes the Huber quantile loss the pinball loss, whose minimiser is the quantile.
# Tolerances in units of each cluster's std. Measured over 8 data/init seeds: max member error
# <= 0.44, mean error of the ensemble-mean quantiles <= 0.143 (mixture), <= 0.09 (normals);
# shifting the labels by +0.25 raises the mean error to >= 0.2 (N(-5,1)), >= 0.4, >= 0.84.
ACCEPT = QRNConfig(
    members=2, hidden=(64, 64), num_quantiles=20, kappa=0.01, learning_rate=3e-4,
    batch_size=256, epochs=100,
)  # fmt: skip
MAX_ERROR, MEAN_ERROR = 0.5, 0.15


def _quantile_errors(model: QRNModel, truth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(max member error, mean error of the member-averaged sorted quantiles) per cluster."""
    q = predict_quantiles(model, np.eye(3))
    member = np.abs(q - truth[:, None, :]).max(axis=(1, 2)) / CLUSTER_SCALES
    ensemble = np.abs(np.sort(q, axis=2).mean(axis=1) - truth).mean(axis=1) / CLUSTER_SCALES
    return member, ensemble


def test_learned_quantiles_match_true_quantiles() -> None:
    obs, labels = _cluster_data(seed=100)
    model = train_qrn(obs, labels, ACCEPT, seed=0)
    member, ensemble = _quantile_errors(model, _true_quantiles())
    assert (member < MAX_ERROR).all(), member
    assert (ensemble < MEAN_ERROR).all(), ensemble


def test_quantile_check_fails_on_shifted_labels() -> None:
    """The acceptance tolerance is tight enough to notice labels off by 0.25."""
    obs, labels = _cluster_data(seed=100)
    model = train_qrn(obs, labels + 0.25, ACCEPT, seed=0)
    _, ensemble = _quantile_errors(model, _true_quantiles())
    assert (ensemble > MEAN_ERROR).all(), ensemble


def _huber_quantile_minimiser(pdf, tau: float, kappa: float) -> float:
    """argmin_theta E[rho^kappa_tau(Y - theta)]: the root of the decreasing function
    E[|tau - 1{Y < theta}| clip(Y - theta, -kappa, kappa)], by bisection on a fine grid."""
    y = np.linspace(-15.0, 15.0, 60001)
    weights = pdf(y) * (y[1] - y[0])
    lo, hi = -15.0, 15.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        u = y - mid
        slope = np.sum(weights * np.abs(tau - (u < 0)) * np.clip(u, -kappa, kappa))
        lo, hi = (mid, hi) if slope > 0 else (lo, mid)
    return 0.5 * (lo + hi)


def _normal_pdf(mean: float, std: float):
    return lambda y: np.exp(-0.5 * ((y - mean) / std) ** 2) / (std * math.sqrt(2 * math.pi))


def test_kappa_acts_on_normalised_targets() -> None:
    """With the paper's kappa = 1 the model learns the Huber-quantile minimiser, with kappa
    measured in units of the label std (targets are normalised), not the plain quantiles."""
    obs, labels = _cluster_data(seed=101)
    kappa_raw = 1.0 * labels.std()
    pdfs = [
        _normal_pdf(-5.0, 1.0),
        _normal_pdf(3.0, 0.5),
        lambda y: 0.5 * _normal_pdf(-2.0, 0.3)(y) + 0.5 * _normal_pdf(4.0, 0.3)(y),
    ]
    oracle = np.array([[_huber_quantile_minimiser(p, t, kappa_raw) for t in TAUS] for p in pdfs])
    # The oracle really differs from the quantiles, by more than the tolerance (in cluster-std
    # units, max over quantiles: 0.56, 0.56, 7.9), so this test says something new.
    gap = np.abs(oracle - _true_quantiles()).max(axis=1) / CLUSTER_SCALES
    assert (gap > MAX_ERROR).all(), gap
    model = train_qrn(obs, labels, dataclasses.replace(ACCEPT, kappa=1.0), seed=1)
    member, ensemble = _quantile_errors(model, oracle)
    assert (member < MAX_ERROR).all(), member
    # Over 9 data/init seeds: member max <= 0.29, ensemble mean <= 0.175. The mixture's errors
    # here are a shared offset of ~0.05 (optimisation noise at a constant learning rate),
    # large only in units of its narrow modes (0.3); hence 0.25 rather than 0.15.
    assert (ensemble < 0.25).all(), ensemble


def test_clipping_targets_before_training() -> None:
    """Labels U(-4, 4) clipped to [-2, 2] have quantiles -2 (tau < 1/4), -4 + 8 tau, 2 (tau
    > 3/4); labels N(50, 1) all clip to 2. Measured over 3 seeds: max error <= 0.18, mean
    error <= 0.047, second state within 0.005 of 2; without clipping 1.8, 0.46 and 48."""
    rng = np.random.default_rng(5)
    n = 2000
    obs = np.eye(2)[np.repeat([0, 1], n)]
    labels = np.concatenate([rng.uniform(-4.0, 4.0, n), rng.normal(50.0, 1.0, n)])
    config = dataclasses.replace(ACCEPT, epochs=60, clip_low=-2.0, clip_high=2.0)
    q = predict_quantiles(train_qrn(obs, labels, config, seed=0), np.eye(2))
    expected = np.clip(-4.0 + 8.0 * TAUS, -2.0, 2.0)
    np.testing.assert_allclose(q[0], np.broadcast_to(expected, (2, 20)), atol=0.35)
    assert np.abs(np.sort(q[0], axis=1).mean(axis=0) - expected).mean() < 0.1
    np.testing.assert_allclose(q[1], 2.0, atol=0.1)


# ----------------------------------------------------------------------------- training


def test_same_seed_is_bit_identical_and_other_seed_differs(
    tiny_model: QRNModel, tiny_data: tuple[np.ndarray, np.ndarray]
) -> None:
    again = train_qrn(*tiny_data, TINY, seed=0)
    other = train_qrn(*tiny_data, TINY, seed=1)
    for a, b in zip(_leaves(tiny_model), _leaves(again), strict=True):
        assert np.array_equal(a, b)
    obs = tiny_data[0][:50]
    assert np.array_equal(predict_quantiles(tiny_model, obs), predict_quantiles(again, obs))
    for a, b in zip(_leaves(tiny_model), _leaves(other), strict=True):
        assert not np.array_equal(a, b)


def test_members_draw_their_own_minibatches(
    monkeypatch: pytest.MonkeyPatch, tiny_data: tuple[np.ndarray, np.ndarray]
) -> None:
    """Start every member from member 0's weights: only their data order can separate them."""
    init = qrn.init_params

    def identical_members(key, obs_dim, config):
        return jax.tree.map(lambda p: jnp.broadcast_to(p[:1], p.shape), init(key, obs_dim, config))

    monkeypatch.setattr(qrn, "init_params", identical_members)
    config = dataclasses.replace(TINY, epochs=1)
    params = _leaves(train_qrn(*tiny_data, config, seed=0))
    for leaf in params:
        assert not np.array_equal(leaf[0], leaf[1])
    # and with one minibatch per epoch (batch = N) the same start stays the same
    full_batch = dataclasses.replace(config, batch_size=len(tiny_data[1]))
    for leaf in _leaves(train_qrn(*tiny_data, full_batch, seed=0)):
        np.testing.assert_allclose(leaf[0], leaf[1], rtol=1e-6, atol=1e-7)


def test_training_reduces_the_loss(tiny_data: tuple[np.ndarray, np.ndarray]) -> None:
    obs, labels = tiny_data
    untrained = train_qrn(obs, labels, dataclasses.replace(TINY, epochs=0), seed=0)
    trained = train_qrn(obs, labels, dataclasses.replace(TINY, epochs=10), seed=0)

    def loss(model: QRNModel) -> float:
        q = predict_quantiles(model, obs)  # (N, M, Q)
        return np.mean(
            [_python_huber_quantile_loss(q[:100, m], labels[:100], 1.0) for m in range(2)]
        )

    assert loss(trained) < 0.7 * loss(untrained)


def test_progress_bar_runs(tiny_data: tuple[np.ndarray, np.ndarray], capsys) -> None:
    train_qrn(*tiny_data, dataclasses.replace(TINY, epochs=1), seed=0, progress=True)
    assert "QRN" in capsys.readouterr().err


def test_train_rejects_bad_inputs(tiny_data: tuple[np.ndarray, np.ndarray]) -> None:
    obs, labels = tiny_data
    with pytest.raises(SuperbError, match="labels"):
        train_qrn(obs, labels[:-1], TINY, seed=0)
    with pytest.raises(SuperbError, match="finite"):
        train_qrn(obs, np.where(np.arange(500) == 3, np.nan, labels), TINY, seed=0)
    with pytest.raises(SuperbError, match="observations"):
        train_qrn(obs[:, 0], labels, TINY, seed=0)
    with pytest.raises(SuperbError, match="empty"):
        train_qrn(obs[:0], labels[:0], TINY, seed=0)


def test_constant_dimension_and_tiny_dataset() -> None:
    """A constant input dimension and N < batch_size train without NaN."""
    obs = np.column_stack([np.linspace(0, 1, 10), np.full(10, 3.0)])
    model = train_qrn(obs, np.linspace(-1, 1, 10), TINY, seed=0)
    # the constant dimension is centred, not scaled: its std is taken as 1, not 0
    np.testing.assert_array_equal(model.obs_std[1], 1.0)
    np.testing.assert_allclose(model.obs_mean, [0.5, 3.0])
    np.testing.assert_allclose(model.obs_std[0], np.linspace(0, 1, 10).std())
    assert np.isfinite(predict_quantiles(model, np.array([[0.5, 100.0]]))).all()


# ----------------------------------------------------------------------------- checkpoints


def test_checkpoint_round_trip(tmp_path, tiny_model: QRNModel) -> None:
    path = tmp_path / "qrn.msgpack"
    save_qrn(path, tiny_model, metadata={"iteration": 3})
    loaded, metadata = load_qrn_with_metadata(path)
    assert metadata == {"iteration": 3}
    assert loaded.config == tiny_model.config
    obs = np.random.default_rng(4).normal(size=(30, 4))
    assert np.array_equal(predict_quantiles(loaded, obs), predict_quantiles(tiny_model, obs))
    assert np.array_equal(load_qrn(path).obs_std, tiny_model.obs_std)


def test_loading_a_truncated_or_foreign_file_raises_data_error(
    tmp_path, tiny_model: QRNModel
) -> None:
    path = tmp_path / "qrn.msgpack"
    save_qrn(path, tiny_model)
    raw = path.read_bytes()
    truncated = tmp_path / "truncated.msgpack"
    truncated.write_bytes(raw[: len(raw) // 2])
    with pytest.raises(DataError):
        load_qrn(truncated)
    with pytest.raises(DataError):
        load_qrn(tmp_path / "missing.msgpack")
    foreign = tmp_path / "foreign.msgpack"
    save_checkpoint(foreign, {"w": np.zeros(3)}, {"kind": "something-else"})
    with pytest.raises(DataError, match="kind"):
        load_qrn(foreign)
    # a QRN checkpoint whose config does not match its parameters
    state, meta = load_checkpoint(path)
    meta["config"]["members"] = 3
    mismatched = tmp_path / "mismatched.msgpack"
    save_checkpoint(mismatched, state, meta)
    with pytest.raises(DataError, match="params"):
        load_qrn(mismatched)
