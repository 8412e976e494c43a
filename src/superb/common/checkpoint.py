"""Checkpoints without pickle: a msgpack file holding a parameter pytree and JSON metadata.

The file is ``flax.serialization.msgpack_serialize({"format": ..., "metadata": <json str>,
"state": <pytree of arrays>})``; loading never executes code from the file. Writes are atomic.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
from flax import serialization

from superb.common.atomic import write_bytes
from superb.errors import DataError, SuperbError

__all__ = [
    "checked_float32",
    "load_checkpoint",
    "load_history",
    "load_kind",
    "load_model_file",
    "read_user_metadata",
    "restore_arrays",
    "save_checkpoint",
    "save_model_file",
]

FORMAT = "superb-checkpoint-v1"


def _to_numpy(tree: Any) -> Any:
    if isinstance(tree, dict):
        return {str(k): _to_numpy(v) for k, v in tree.items()}
    if isinstance(tree, (list, tuple)):
        return {str(i): _to_numpy(v) for i, v in enumerate(tree)}
    return np.asarray(tree)


def save_checkpoint(
    path: str | os.PathLike[str], state: Any, metadata: dict[str, Any] | None = None
) -> None:
    """Write ``state`` (a nested dict of arrays, e.g. Flax params) and JSON-able metadata.

    Lists and tuples in ``state`` are stored as dicts keyed "0", "1", ...
    """
    payload = {
        "format": FORMAT,
        "metadata": json.dumps(metadata or {}, sort_keys=True),
        "state": _to_numpy(serialization.to_state_dict(state)),
    }
    write_bytes(path, serialization.msgpack_serialize(payload))


def load_checkpoint(path: str | os.PathLike[str]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Read a checkpoint: ``(state as nested dict of numpy arrays, metadata)``.

    Raises :class:`DataError` naming the file when it is missing, truncated or not a
    checkpoint. Use ``flax.serialization.from_state_dict(template, state)`` to restore a
    typed pytree.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as error:
        raise DataError("file", f"cannot read: {error.strerror}", str(path)) from None
    try:
        payload = serialization.msgpack_restore(raw)
    except Exception:
        raise DataError(
            "file", "not a msgpack checkpoint (truncated or corrupt)", str(path)
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise DataError("format", f"not a {FORMAT} file", str(path))
    try:
        metadata = json.loads(payload["metadata"])
    except (KeyError, TypeError, json.JSONDecodeError):
        raise DataError("metadata", "missing or not JSON", str(path)) from None
    if "state" not in payload:
        raise DataError("state", "missing", str(path))
    return payload["state"], metadata


def load_kind(path: str | os.PathLike[str], kind: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """:func:`load_checkpoint`, refusing files whose metadata ``kind`` is not ``kind``."""
    state, info = load_checkpoint(path)
    if info.get("kind") != kind:
        raise DataError("kind", f"not a {kind} checkpoint", str(path))
    return state, info


def checked_float32(value: Any, shape: tuple[int, ...]) -> Any:
    """``value`` as a float32 JAX array of ``shape``; ValueError when it is not one."""
    import jax.numpy as jnp

    array = np.asarray(value)
    if array.shape != tuple(shape) or array.dtype != np.float32:
        raise ValueError(f"expected float32 {tuple(shape)}, found {array.dtype} {array.shape}")
    return jnp.asarray(array)


def restore_arrays(
    state: dict[str, Any], shapes: dict[str, Any], path: str | os.PathLike[str]
) -> dict[str, Any]:
    """The entries of ``state`` named in ``shapes`` (a tree whose leaves are shape tuples), as
    float32 JAX arrays; :class:`DataError` when names, shapes or dtypes do not match."""
    import jax

    arrays = {key: state.get(key) for key in shapes}
    if jax.tree.structure(shapes, is_leaf=lambda x: isinstance(x, tuple)) != jax.tree.structure(
        arrays
    ):
        raise DataError("state", "parameter names do not match the config", str(path))
    try:
        return jax.tree.map(checked_float32, arrays, shapes)
    except ValueError as error:
        raise DataError(
            "state", f"parameters do not match the config: {error}", str(path)
        ) from None


def save_model_file(
    path: str | os.PathLike[str],
    kind: str,
    model: Any,
    fields: tuple[str, ...],
    metadata: dict[str, Any] | None = None,
) -> None:
    """Write a trained model of ``kind``: the arrays ``fields`` of ``model``, its config
    (``model.config.to_json()``), ``obs_dim``/``act_dim`` and JSON-able ``metadata``."""
    import jax

    state = {name: getattr(model, name) for name in fields}
    info = {
        "kind": kind,
        "config": model.config.to_json(),
        "obs_dim": model.obs_dim,
        "act_dim": model.act_dim,
        "user": metadata or {},
    }
    save_checkpoint(path, jax.device_get(state), info)


def load_model_file(
    path: str | os.PathLike[str],
    kind: str,
    config_class: Any,
    shapes: Any,
) -> tuple[dict[str, Any], Any, dict[str, Any]]:
    """Read a :func:`save_model_file` file: ``(state, config, arrays)``.

    ``shapes(config, obs_dim, act_dim)`` gives the expected shape tree of the arrays (its
    ``params`` entry may be a function returning initial parameters: their shapes are used);
    ``arrays`` are those entries as checked float32 JAX arrays. A bad config, name, shape or
    dtype is a :class:`DataError` naming the file.
    """
    import jax

    state, info = load_kind(path, kind)
    try:
        config = config_class(**info["config"])
        obs_dim, act_dim = int(info["obs_dim"]), int(info["act_dim"])
    except (KeyError, TypeError, ValueError, SuperbError) as error:
        raise DataError("config", f"invalid {kind} config: {error}", str(path)) from None
    expected = shapes(config, obs_dim, act_dim)
    if callable(expected.get("params")):
        params = jax.eval_shape(expected["params"])
        expected["params"] = jax.tree.map(lambda spec: spec.shape, params)
    return state, config, restore_arrays(state, expected, path)


def read_user_metadata(path: str | os.PathLike[str], kind: str) -> dict[str, Any]:
    """The caller's metadata stored by :func:`save_model_file`."""
    user = load_kind(path, kind)[1].get("user", {})
    return user if isinstance(user, dict) else {}


def load_history(
    state: dict[str, Any], keys: tuple[str, ...], path: str | os.PathLike[str]
) -> dict[str, Any]:
    """A learner's training history from its checkpoint ``state``: exactly ``keys`` and
    ``"step"``, as JAX arrays; :class:`DataError` naming the file otherwise."""
    import jax.numpy as jnp

    raw = state.get("history")
    if not isinstance(raw, dict) or set(raw) != {*keys, "step"}:
        raise DataError("history", "missing or with unexpected keys", str(path))
    return {key: jnp.asarray(np.asarray(raw[key])) for key in raw}
