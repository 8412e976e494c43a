"""Training that is stopped and continued ends where an uninterrupted run ends.

The oracle is the uninterrupted run itself: the same learner, config and seed, trained in
one go. A stop is simulated by a ``log`` callback that raises after a given chunk; the
training state is saved after every chunk (``every_s=0``).
"""

from __future__ import annotations

import dataclasses
import logging

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from superb.common.checkpoint import save_checkpoint
from superb.common.resumable import TrainingCheckpoint, run_chunks
from tests.conftest import assert_same_leaves


class Stop(Exception):
    pass


def _stopping_at(chunk: int, seen: list | None = None):
    def log(step: int, info: dict[str, float]) -> None:
        if seen is not None:
            seen.append((step, info))
        if step == chunk:
            raise Stop

    return log


def _leaves(tree) -> list[np.ndarray]:
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


def _assert_same(a, b) -> None:
    assert len(_leaves(a)) == len(_leaves(b))
    assert_same_leaves(a, b)


# ------------------------------------------------------------------ the loop, on a toy learner


def _toy_chunk(state, start: int, length: int):
    """Noisy gradient steps on (w - 3)^2 whose noise depends on the global step only."""
    w, count = state["w"], state["count"]
    losses = []
    for t in range(start, start + length):
        noise = jax.random.normal(jax.random.fold_in(jax.random.key(0), t))
        w = w - 0.1 * (2 * (w - 3.0) + noise)
        losses.append((w - 3.0) ** 2)
        count = count + 1
    return {"w": w, "count": count}, {"loss": jnp.mean(jnp.stack(losses))}


def _toy_start():
    return {"w": jnp.zeros(()), "count": jnp.zeros((), jnp.int32)}


def _toy(checkpoint=None, log=None):
    return run_chunks(
        _toy_chunk,
        _toy_start(),
        steps=23,
        chunk_steps=5,
        history_keys=("loss",),
        desc="toy",
        log_chunk=log,
        checkpoint=checkpoint,
    )


def test_a_stopped_loop_continues_to_the_uninterrupted_result(tmp_path) -> None:
    whole_state, whole_history = _toy()
    checkpoint = TrainingCheckpoint(tmp_path / "toy.msgpack", {"seed": 0}, every_s=0)
    with pytest.raises(Stop):
        _toy(checkpoint, _stopping_at(15))
    assert checkpoint.path.exists()  # saved after chunk 2 (step 10); chunk 3 never saved
    replayed: list = []
    state, history = _toy(checkpoint, _stopping_at(-1, replayed))
    _assert_same(state, whole_state)
    assert int(state["count"]) == 23  # 10 restored + 13 trained, not 23 + 13
    assert history["step"] == [5, 10, 15, 20, 23]
    np.testing.assert_array_equal(
        np.asarray(history["loss"], np.float32), np.asarray(whole_history["loss"], np.float32)
    )
    # the continued run logs the restored chunks again, then the new ones: a whole log
    assert [step for step, _ in replayed] == [5, 10, 15, 20, 23]


def test_the_state_is_saved_only_as_often_as_asked(tmp_path) -> None:
    checkpoint = TrainingCheckpoint(tmp_path / "toy.msgpack", {"seed": 0}, every_s=3600)
    with pytest.raises(Stop):
        _toy(checkpoint, _stopping_at(15))
    assert not checkpoint.path.exists()


def test_other_settings_or_a_damaged_file_start_from_the_beginning(tmp_path, caplog) -> None:
    whole_state, _ = _toy()
    path = tmp_path / "toy.msgpack"
    with pytest.raises(Stop):
        _toy(TrainingCheckpoint(path, {"seed": 0}, every_s=0), _stopping_at(15))
    other = TrainingCheckpoint(path, {"seed": 1}, every_s=0)
    replayed: list = []
    with caplog.at_level(logging.WARNING, logger="superb"):
        state, _ = _toy(other, _stopping_at(-1, replayed))
    assert "other settings" in caplog.text
    assert replayed[0][0] == 5  # nothing restored: the first chunk was trained again
    _assert_same(state, whole_state)

    for damage in (b"not msgpack", None):
        if damage is None:  # a valid file whose arrays have the wrong shape
            save_checkpoint(
                path,
                {
                    "state": {"w": np.zeros(3), "count": np.zeros((), np.int32)},
                    "history": {"loss": np.zeros(1), "step": np.array([5])},
                },
                {"kind": "superb-training-progress", "fingerprint": '{"seed": 0}', "done": 5},
            )
        else:
            path.write_bytes(damage)
        caplog.clear()
        with caplog.at_level(logging.WARNING, logger="superb"):
            state, _ = _toy(TrainingCheckpoint(path, {"seed": 0}, every_s=0))
        assert "damaged training state" in caplog.text
        _assert_same(state, whole_state)


def test_notes_travel_with_the_state(tmp_path) -> None:
    kept: list = []
    restored: list = []
    checkpoint = TrainingCheckpoint(
        tmp_path / "toy.msgpack",
        {"seed": 0},
        every_s=0,
        save_notes=lambda: list(kept),
        load_notes=restored.extend,
    )

    def log(step: int, info: dict[str, float]) -> None:
        kept.append(step)
        if step == 15:
            raise Stop

    with pytest.raises(Stop):
        _toy(checkpoint, log)
    _toy(checkpoint)
    assert restored == [5, 10]  # the notes of the last save, after step 10


def test_discard_removes_the_saved_state(tmp_path) -> None:
    checkpoint = TrainingCheckpoint(tmp_path / "toy.msgpack", {"seed": 0}, every_s=0)
    with pytest.raises(Stop):
        _toy(checkpoint, _stopping_at(10))
    assert checkpoint.path.exists()
    checkpoint.discard()
    checkpoint.discard()  # idempotent
    assert not checkpoint.path.exists()


# ------------------------------------------------------------------ the learners


def _iql_data():
    rng = np.random.default_rng(5)
    n = 300
    return (
        rng.normal(size=(n, 3)),
        rng.uniform(-1, 1, (n, 2)),
        rng.normal(size=n),
        rng.normal(size=(n, 3)),
        rng.random(n) > 0.1,
    )


def _counting(monkeypatch, module, name: str) -> list:
    """Count the calls of ``module.name`` (a learner's jitted chunk or epoch) from now on."""
    calls: list = []
    original = getattr(module, name)
    monkeypatch.setattr(module, name, lambda *a, **k: calls.append(1) or original(*a, **k))
    return calls


def _stopped_then_continued(train, tmp_path, stop_at: int, monkeypatch, chunk):
    """``train(log=..., checkpoint=...)`` stopped after the chunk ending at ``stop_at``, then
    run again with the same checkpoint. The state was saved one chunk before the stop, so
    the continued run must train exactly two chunks (``chunk``: the learner's module and
    the name of its chunk function); a run that ignored the saved state would train all."""
    checkpoint = TrainingCheckpoint(tmp_path / "state.msgpack", {"seed": 7}, every_s=0)
    with pytest.raises(Stop):
        train(log=_stopping_at(stop_at), checkpoint=checkpoint)
    assert checkpoint.path.exists()
    calls = _counting(monkeypatch, *chunk)
    continued = train(checkpoint=checkpoint)
    assert len(calls) == 2
    return continued


def _assert_same_model(continued, whole) -> None:
    _assert_same(continued.params, whole.params)
    assert set(continued.history) == set(whole.history)
    for key in whole.history:
        np.testing.assert_array_equal(continued.history[key], whole.history[key])


def test_cql_stopped_and_continued_matches_uninterrupted(tmp_path, monkeypatch) -> None:
    """CQL carries a PRNG key in its state (the actions sampled inside updates)."""
    from superb.agents import cql
    from superb.agents.cql import train_cql
    from tests.test_cql import CONFIG, bandit_data

    config = dataclasses.replace(CONFIG, steps=60, chunk_steps=20)
    whole = train_cql(*bandit_data(), config, seed=7)
    continued = _stopped_then_continued(
        lambda **kw: train_cql(*bandit_data(), config, seed=7, **kw),
        tmp_path,
        40,
        monkeypatch,
        (cql, "_train_chunk"),
    )
    _assert_same_model(continued, whole)


def test_dt_stopped_and_continued_matches_uninterrupted(tmp_path, monkeypatch) -> None:
    from superb.agents import dt
    from superb.agents.dt import train_dt
    from tests.test_dt import TOY, _toy_data

    data, rtg = _toy_data()
    config = dataclasses.replace(TOY, steps=30, chunk_steps=10)
    whole = train_dt(data, rtg, config, seed=3)
    continued = _stopped_then_continued(
        lambda **kw: train_dt(data, rtg, config, seed=3, **kw),
        tmp_path,
        20,
        monkeypatch,
        (dt, "_train_chunk"),
    )
    _assert_same_model(continued, whole)


def test_iql_stopped_and_continued_matches_uninterrupted(tmp_path, monkeypatch) -> None:
    from superb.agents import iql
    from superb.agents.iql import IQLConfig, train_iql

    config = IQLConfig(hidden=(16, 16), steps=60, chunk_steps=20, batch_size=32, discount=0.9)
    whole = train_iql(*_iql_data(), config, seed=7)
    continued = _stopped_then_continued(
        lambda **kw: train_iql(*_iql_data(), config, seed=7, **kw),
        tmp_path,
        40,
        monkeypatch,
        (iql, "_train_chunk"),
    )
    _assert_same_model(continued, whole)
    # the oracle is not trivially met: fewer updates give other parameters
    short = train_iql(*_iql_data(), dataclasses.replace(config, steps=40), seed=7)
    assert not np.array_equal(_leaves(short.params)[0], _leaves(whole.params)[0])


def test_policy_stopped_and_continued_matches_uninterrupted(tmp_path, monkeypatch) -> None:
    """Epochs are the policy's chunks; the periodic evaluations come back from the notes."""
    from superb.agents import rvs
    from superb.agents.rvs import PolicyConfig, train_policy

    rng = np.random.default_rng(2)
    s, a, g = rng.normal(size=(200, 3)), rng.uniform(-1, 1, (200, 2)), rng.normal(size=200)
    config = PolicyConfig(hidden=(16,), batch_size=32, epochs=6, learning_rate=3e-3)

    def train(evaluated: list, **kw):
        return train_policy(
            s, a, g, config, seed=4, every=2, on_epoch=lambda e, m: evaluated.append(e), **kw
        )

    whole = train([])
    evaluated: list = []
    checkpoint = TrainingCheckpoint(
        tmp_path / "policy.msgpack",
        {"seed": 4},
        every_s=0,
        save_notes=lambda: list(evaluated),
        load_notes=evaluated.extend,
    )
    with pytest.raises(Stop):
        train(evaluated, log=_stopping_at(5), checkpoint=checkpoint)
    assert evaluated == [2, 4]
    evaluated.clear()  # a fresh process: nothing but the saved notes
    epochs = _counting(monkeypatch, rvs, "_train_epoch")
    continued = train(evaluated, checkpoint=checkpoint)
    _assert_same(continued.params, whole.params)
    assert len(epochs) == 2  # epochs 5 and 6: the state was saved after epoch 4
    assert evaluated == [2, 4, 6]  # 2 and 4 from the notes, 6 evaluated now


def test_qrn_fit_stopped_and_continued_matches_uninterrupted(tmp_path, monkeypatch) -> None:
    from superb.core import qrn
    from superb.core.qrn import QRNConfig, train_qrn

    rng = np.random.default_rng(3)
    obs, labels = rng.normal(size=(256, 2)), rng.normal(size=256)
    config = QRNConfig(members=2, hidden=(8,), epochs=4, batch_size=64)
    whole = train_qrn(obs, labels, config, seed=1)
    continued = _stopped_then_continued(
        lambda **kw: train_qrn(obs, labels, config, seed=1, **kw),
        tmp_path,
        3,
        monkeypatch,
        (qrn, "_train_epoch"),
    )
    _assert_same(continued.params, whole.params)
