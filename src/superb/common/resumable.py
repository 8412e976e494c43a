"""Training in chunks of updates that survives being stopped: the shared loop of the learners.

IQL, CQL and DT run ``steps`` updates in jitted chunks; the RvS policy runs epochs. Each is a
loop "train a chunk, record its mean diagnostics, log them, move the bar", written once here
as :func:`run_chunks`. With a :class:`TrainingCheckpoint`, the loop also saves its training
state (parameters, optimiser states, the diagnostics so far and the number of updates done)
every ``every_s`` seconds, and a later call with the same ``fingerprint`` continues from the
saved state instead of starting again. The learners draw update ``t``'s minibatch from
``fold_in(key, t)`` (or epoch ``e``'s permutation from ``fold_in(key, e)``), so a continued
run ends with the parameters of an uninterrupted one, bit for bit on CPU.

The file is a :mod:`superb.common.checkpoint` msgpack file (no pickle), written atomically;
a damaged file or one whose fingerprint differs is set aside with a warning and training
starts from the beginning.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from superb.common.checkpoint import load_kind, save_checkpoint
from superb.common.progress import progress_bar
from superb.errors import DataError

__all__ = ["PROGRESS_KIND", "TrainingCheckpoint", "run_chunks", "stacked_history"]

log = logging.getLogger("superb")

PROGRESS_KIND = "superb-training-progress"


def _no_notes() -> Any:
    return None


def _ignore_notes(notes: Any) -> None:
    return None


@dataclass(frozen=True)
class TrainingCheckpoint:
    """Where and how often :func:`run_chunks` saves its training state.

    ``fingerprint`` is JSON-able and names everything the training depends on (the learner's
    config, its seed, the data's shape): a saved state is only continued under an equal one.
    ``save_notes()`` gives JSON the caller wants kept with the state (e.g. the evaluations
    done so far); ``load_notes(notes)`` receives it back when a saved state is continued.
    """

    path: Path
    fingerprint: dict[str, Any]
    every_s: float = 300.0
    save_notes: Callable[[], Any] = field(default=_no_notes, compare=False)
    load_notes: Callable[[Any], None] = field(default=_ignore_notes, compare=False)

    def discard(self) -> None:
        """Remove the saved state (once the finished model is saved)."""
        Path(self.path).unlink(missing_ok=True)


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, default=str)


def _is_key(leaf: Any) -> bool:
    import jax

    return hasattr(leaf, "dtype") and jax.dtypes.issubdtype(leaf.dtype, jax.dtypes.prng_key)


def _plain(tree: Any) -> Any:
    """``tree`` with typed PRNG keys as their raw uint32 data (msgpack stores plain arrays)."""
    import jax

    return jax.tree.map(lambda x: jax.random.key_data(x) if _is_key(x) else x, tree)


def _typed_like(template: Any, tree: Any) -> Any:
    """``tree`` (plain arrays) with the leaves that are keys in ``template`` wrapped again."""
    import jax

    def restore(model: Any, leaf: Any) -> Any:
        if _is_key(model):
            return jax.random.wrap_key_data(leaf, impl=jax.random.key_impl(model))
        return jax.numpy.asarray(leaf)

    return jax.tree.map(restore, template, tree)


def _save(
    checkpoint: TrainingCheckpoint, state: Any, done: int, history: dict[str, list[Any]]
) -> None:
    import jax

    arrays = {
        "state": jax.device_get(_plain(state)),
        "history": {key: np.asarray(values) for key, values in history.items()},
    }
    metadata = {
        "kind": PROGRESS_KIND,
        "fingerprint": _canonical(checkpoint.fingerprint),
        "done": done,
        "notes": checkpoint.save_notes(),
    }
    save_checkpoint(checkpoint.path, arrays, metadata)


def _load(
    checkpoint: TrainingCheckpoint, template: Any, history_keys: tuple[str, ...]
) -> tuple[Any, int, dict[str, list[Any]], Any] | None:
    """The saved ``(state, done, history, notes)``, or None when there is nothing to continue."""
    import jax
    from flax import serialization

    path = Path(checkpoint.path)
    if not path.exists():
        return None
    try:
        saved, info = load_kind(path, PROGRESS_KIND)
        if info.get("fingerprint") != _canonical(checkpoint.fingerprint):
            log.warning("%s: saved for other settings: training from the start", path)
            return None
        done = int(info["done"])
        raw = saved["history"]
        if set(raw) != set(history_keys) | {"step"}:
            raise DataError("history", "unexpected keys", str(path))
        history = {key: list(np.atleast_1d(np.asarray(raw[key]))) for key in raw}
        if not all(len(values) == len(history["step"]) for values in history.values()):
            raise DataError("history", "entries of different lengths", str(path))
        if history["step"] and int(history["step"][-1]) != done:
            raise DataError("history", "last step differs from the steps done", str(path))
        plain = _plain(template)
        state = serialization.from_state_dict(plain, saved["state"])
        mismatch = [
            f"{a.shape} {a.dtype} vs {np.shape(b)} {np.asarray(b).dtype}"
            for a, b in zip(jax.tree.leaves(plain), jax.tree.leaves(state), strict=True)
            if a.shape != np.shape(b) or a.dtype != np.asarray(b).dtype
        ]
        if mismatch:
            raise DataError("state", f"arrays do not match: {mismatch[0]}", str(path))
    except (DataError, KeyError, TypeError, ValueError) as error:
        log.warning("%s: damaged training state (%s): training from the start", path, error)
        return None
    return _typed_like(template, state), done, history, info.get("notes")


def run_chunks(
    train_chunk: Callable[[Any, int, int], tuple[Any, dict[str, Any]]],
    state: Any,
    *,
    steps: int,
    chunk_steps: int,
    history_keys: tuple[str, ...],
    desc: str,
    unit: str = "step",
    progress: bool = False,
    postfix: Callable[[dict[str, Any]], dict[str, str]] | None = None,
    log_chunk: Callable[[int, dict[str, float]], None] | None = None,
    after_chunk: Callable[[int, Any], None] | None = None,
    checkpoint: TrainingCheckpoint | None = None,
) -> tuple[Any, dict[str, list[Any]]]:
    """Run ``train_chunk(state, start, length) -> (state, info)`` until ``steps`` are done.

    Chunks are ``chunk_steps`` long (the last may be shorter) and start at ``start`` = the
    updates done so far. After each: ``info[k]`` (``k`` in ``history_keys``) is appended to
    the history with the step count, ``log_chunk(done, {k: float})`` is called, the bar moves
    (``postfix(info)`` gives its text), then ``after_chunk(done, state)``. Returns the final
    state and the history ``{k: [chunk means], "step": [updates done]}``.

    With ``checkpoint``, a saved state with an equal fingerprint is continued (its history is
    passed to ``log_chunk`` again, so a log that was cleared is whole again), and the state is
    saved every ``checkpoint.every_s`` seconds. ``state`` must be the freshly initialised
    state: it is the template the saved arrays are read into.
    """
    history: dict[str, list[Any]] = {key: [] for key in (*history_keys, "step")}
    done = 0
    if checkpoint is not None and (saved := _load(checkpoint, state, history_keys)) is not None:
        state, done, history, notes = saved
        checkpoint.load_notes(notes)
        log.info("%s: continuing %s from %d of %d", checkpoint.path, desc, done, steps)
        if log_chunk is not None:
            for i, step in enumerate(history["step"]):
                log_chunk(int(step), {key: float(history[key][i]) for key in history_keys})
    bar = progress_bar(total=steps, initial=done, desc=desc, unit=unit, disable=not progress)
    last_save = time.monotonic()
    while done < steps:
        length = min(chunk_steps, steps - done)
        state, info = train_chunk(state, done, length)
        done += length
        for key in history_keys:
            history[key].append(info[key])
        history["step"].append(done)
        if log_chunk is not None:
            log_chunk(done, {key: float(info[key]) for key in history_keys})
        if progress and postfix is not None:
            bar.set_postfix(**postfix(info), refresh=False)
        bar.update(length)
        if after_chunk is not None:
            after_chunk(done, state)
        if (
            checkpoint is not None
            and done < steps
            and time.monotonic() - last_save >= checkpoint.every_s
        ):
            _save(checkpoint, state, done, history)
            last_save = time.monotonic()
    bar.close()
    return state, history


def stacked_history(history: dict[str, list[Any]]) -> dict[str, Any]:
    """:func:`run_chunks`'s history as JAX arrays (``step`` as int32), as models keep it."""
    import jax.numpy as jnp

    return {
        **{key: jnp.stack(values) for key, values in history.items() if key != "step"},
        "step": jnp.asarray(np.asarray(history["step"]), jnp.int32),
    }
