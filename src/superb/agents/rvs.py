"""The return-conditioned RvS policy p(a | s, g), and BC / filtered BC as flags of it.

One trainer covers the three policies of the paper's tables:

- **RvS** (``conditioned=True``): an MLP on (normalised state, normalised return label).
- **BC** (``conditioned=False``): the same MLP on the state alone; the label is never read.
- **%BC** (``filter_top_fraction=x``): either of the above trained only on the steps of the
  top ``x`` fraction of trajectories by return (:func:`top_fraction_mask`).

Model (Appendix B.2, following Emmons et al. 2021): ReLU MLP, 2 x 1024 in the paper. Inputs
are normalised by the mean and standard deviation of the training inputs (states, and the
return label as a scalar); actions are not normalised. ``normalize_inputs=False`` feeds raw
states and labels, as the published RvS-R does (the ``rvsr`` column).

Action head. The mean is **linear** (no tanh): :func:`act` clips it to
``[-action_bound, action_bound]``. Dataset actions in the target environments are often
clipped to [-1, 1] and pile up at the bounds; a tanh mean would need infinite pre-activations
to reach them and its gradient vanishes there, while a linear mean learns the conditional mean
of the data, which lies inside the bounds anyway.

``loss="gaussian"`` (default): a Gaussian with a *state-independent* learned log-std per action
dimension (as in the RvS code), trained by negative log-likelihood. The log-std is
soft-clamped to ``[log_std_min, log_std_max]`` with softplus (smooth, never a zero gradient
inside the bounds). Evaluation uses the mean. ``loss="mse"``: regression of the mean; its
likelihood is taken as a unit-variance Gaussian.

Training runs whole epochs inside one jitted ``jax.lax.scan`` over minibatches, reshuffled
every epoch from the seed (the last incomplete minibatch of an epoch is dropped, so every
step has the same shape); AdamW with weight decay on the weight matrices only. On CPU the
same seed and data give bit-identical parameters.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from superb.common.checkpoint import (
    load_model_file,
    read_user_metadata,
    save_model_file,
)
from superb.common.checks import finite_float_array, is_int, is_real, observation_batch
from superb.common.networks import (
    bounded_log_std,
    dense_stack,
    gaussian_log_prob,
    sample_gaussian,
)
from superb.common.normalization import mean_std
from superb.common.resumable import TrainingCheckpoint, run_chunks
from superb.common.training import scan_updates
from superb.errors import SuperbError

__all__ = [
    "LOSSES",
    "PolicyConfig",
    "PolicyModel",
    "TrainState",
    "act",
    "create",
    "load_policy",
    "log_prob",
    "policy_std",
    "read_policy_metadata",
    "sample_actions",
    "save_policy",
    "top_fraction_mask",
    "train_policy",
    "update",
]

LOSSES: tuple[str, ...] = ("gaussian", "mse")
CHECKPOINT_KIND = "superb-policy-v1"


# ---------------------------------------------------------------------------- configuration


@dataclass(frozen=True)
class PolicyConfig:
    """Hyperparameters of the policy and its training (paper: Appendix B.2)."""

    hidden: tuple[int, ...] = (1024, 1024)
    learning_rate: float = 1e-3
    # The paper names AdamW but no decay; its PyTorch code most likely used torch's AdamW
    # default, 1e-2 (decoupled, multiplied by the learning rate as in torch and optax). It is
    # applied to the weight matrices only, not to biases or the log-std.
    weight_decay: float = 1e-2
    batch_size: int = 1024
    epochs: int = 100  # paper: 100 for AntMaze, 400 for D4RL-gym
    loss: str = "gaussian"
    conditioned: bool = True  # False: behaviour cloning, the return label is not an input
    filter_top_fraction: float | None = None  # e.g. 0.1 for 10%BC
    log_std_min: float = -5.0
    log_std_max: float = 2.0
    action_bound: float | None = 1.0  # act() clips the mean to [-bound, bound]; None: no clip
    normalize_inputs: bool = True  # False: raw states and labels (RvS-R as published)

    def __post_init__(self) -> None:
        hidden = self.hidden
        if isinstance(hidden, list):  # configs read from JSON/YAML hold lists
            hidden = tuple(hidden)
            object.__setattr__(self, "hidden", hidden)
        if not isinstance(hidden, tuple) or not all(is_int(h) and h > 0 for h in hidden):
            raise SuperbError(f"policy hidden must be a tuple of positive ints, got {hidden!r}")
        _check_positive("learning_rate", self.learning_rate)
        if not is_real(self.weight_decay) or not self.weight_decay >= 0:
            raise SuperbError(f"policy weight_decay must be >= 0, got {self.weight_decay!r}")
        for name in ("batch_size", "epochs"):
            value = getattr(self, name)
            if not is_int(value) or value < 1:
                raise SuperbError(f"policy {name} must be a positive int, got {value!r}")
        if self.loss not in LOSSES:
            raise SuperbError(f"policy loss must be one of {LOSSES}, got {self.loss!r}")
        for name in ("conditioned", "normalize_inputs"):
            if not isinstance(getattr(self, name), bool):
                raise SuperbError(f"policy {name} must be a bool, got {getattr(self, name)!r}")
        fraction = self.filter_top_fraction
        if fraction is not None and not (is_real(fraction) and 0 < fraction <= 1):
            raise SuperbError(f"policy filter_top_fraction must be in (0, 1], got {fraction!r}")
        low, high = self.log_std_min, self.log_std_max
        if not (is_real(low) and is_real(high) and math.isfinite(low + high) and low < high):
            raise SuperbError(
                f"policy log_std_min < log_std_max must be finite, got {low!r}, {high!r}"
            )
        if self.action_bound is not None:
            _check_positive("action_bound", self.action_bound)

    def to_json(self) -> dict[str, Any]:
        """A JSON-able dict; ``PolicyConfig(**d)`` restores it."""
        data = dataclasses.asdict(self)
        data["hidden"] = list(self.hidden)
        return data


def _check_positive(name: str, value: Any) -> None:
    if not is_real(value) or not (math.isfinite(value) and value > 0):
        raise SuperbError(f"policy {name} must be a positive finite number, got {value!r}")


# ---------------------------------------------------------------------------- model


class _MLP(nn.Module):
    """ReLU MLP returning (mean, raw log-std); the log-std is a free parameter vector."""

    hidden: tuple[int, ...]
    act_dim: int

    @nn.compact
    def __call__(self, x: jax.Array) -> tuple[jax.Array, jax.Array]:
        mean = dense_stack(x, self.hidden, self.act_dim)
        raw_log_std = self.param("log_std", nn.initializers.zeros, (self.act_dim,))
        return mean, raw_log_std


@struct.dataclass
class PolicyModel:
    """A trained policy: parameters, normalisation statistics and its (static) config.

    Training history is not part of the model (a growing leaf would make every jitted call
    with a newer model compile again): :func:`train_policy` reports it through ``log``.
    """

    params: Any
    obs_mean: jax.Array
    obs_std: jax.Array
    ret_mean: jax.Array
    ret_std: jax.Array
    config: PolicyConfig = struct.field(pytree_node=False)

    @property
    def obs_dim(self) -> int:
        return int(self.obs_mean.shape[0])

    @property
    def act_dim(self) -> int:
        return int(self.params["params"]["log_std"].shape[0])


def _module(config: PolicyConfig, act_dim: int) -> _MLP:
    return _MLP(hidden=config.hidden, act_dim=act_dim)


def _log_std(params: Any, config: PolicyConfig) -> jax.Array:
    raw = params["params"]["log_std"]
    if config.loss == "mse":
        return jnp.zeros_like(raw)
    return bounded_log_std(raw, config.log_std_min, config.log_std_max)


def _policy_inputs(
    obs_mean: jax.Array,
    obs_std: jax.Array,
    ret_mean: jax.Array,
    ret_std: jax.Array,
    observations: jax.Array,
    targets: jax.Array | None,
    conditioned: bool,
) -> jax.Array:
    """The network input: normalised states, plus the normalised return when conditioned."""
    x = (observations - obs_mean) / obs_std
    if not conditioned:
        return x
    g = (targets - ret_mean) / ret_std
    return jnp.concatenate([x, g[:, None]], axis=1)


_policy_inputs_jit = jax.jit(_policy_inputs, static_argnames="conditioned")


def _loss(params: Any, inputs: jax.Array, actions: jax.Array, config: PolicyConfig) -> jax.Array:
    mean, _ = _module(config, actions.shape[1]).apply(params, inputs)
    if config.loss == "mse":
        return jnp.mean(jnp.square(mean - actions))
    return jnp.mean(-gaussian_log_prob(mean, _log_std(params, config), actions))


# ---------------------------------------------------------------------------- training


def _decay_mask(params: Any) -> Any:
    """Weight decay on Dense kernels only."""
    return jax.tree_util.tree_map_with_path(
        lambda path, _: getattr(path[-1], "key", None) == "kernel", params
    )


def _optimizer(config: PolicyConfig) -> optax.GradientTransformation:
    return optax.adamw(config.learning_rate, weight_decay=config.weight_decay, mask=_decay_mask)


def _init_params(config: PolicyConfig, key: jax.Array, in_dim: int, act_dim: int) -> Any:
    return _module(config, act_dim).init(key, jnp.zeros((1, in_dim), jnp.float32))


@struct.dataclass
class TrainState:
    """What training updates: the parameters and the AdamW state."""

    params: Any
    opt_state: Any


def create(config: PolicyConfig, key: jax.Array, in_dim: int, act_dim: int) -> TrainState:
    """Fresh parameters for inputs of width ``in_dim`` (state, plus 1 when conditioned)."""
    params = _init_params(config, key, in_dim, act_dim)
    return TrainState(params, _optimizer(config).init(params))


def _update(
    state: TrainState, batch: dict[str, jax.Array], config: PolicyConfig
) -> tuple[TrainState, dict[str, jax.Array]]:
    loss, grads = jax.value_and_grad(_loss)(state.params, batch["inputs"], batch["actions"], config)
    updates, opt_state = _optimizer(config).update(grads, state.opt_state, state.params)
    return TrainState(optax.apply_updates(state.params, updates), opt_state), {"loss": loss}


update = jax.jit(_update, static_argnames="config")
update.__doc__ = """One AdamW step on a minibatch of normalised inputs and actions,
``{"inputs": (B, in_dim), "actions": (B, act_dim)}``: ``(new state, {"loss": ...})``."""


@functools.partial(
    jax.jit,
    static_argnames=("config", "batch_size", "steps"),
    donate_argnames=("state",),
)
def _train_epoch(
    state: TrainState,
    inputs: jax.Array,
    actions: jax.Array,
    key: jax.Array,
    *,
    config: PolicyConfig,
    batch_size: int,
    steps: int,
) -> tuple[TrainState, dict[str, jax.Array]]:
    """One epoch: a fresh permutation, then ``steps`` updates in one ``lax.scan``."""
    order = jax.random.permutation(key, inputs.shape[0])[: steps * batch_size]

    def step(state: TrainState, index: jax.Array) -> tuple[TrainState, dict[str, jax.Array]]:
        return _update(state, {"inputs": inputs[index], "actions": actions[index]}, config)

    return scan_updates(step, state, order.reshape(steps, batch_size))


def top_fraction_mask(
    trajectory_ids: np.ndarray, trajectory_scores: np.ndarray, fraction: float
) -> np.ndarray:
    """Per-step mask of the steps that belong to the top ``fraction`` of trajectories by score.

    ``trajectory_ids[i]`` is the trajectory of step ``i``, an index into ``trajectory_scores``
    (one score per trajectory, e.g. its discounted return, as
    :func:`superb.pipeline.stages.trajectory_scores` gives). Only trajectories with at least
    one step are ranked; ``ceil(fraction * n)`` of the ``n`` of them are kept, at least one.
    Ties go to the lower index, so the result is deterministic.
    """
    ids = np.asarray(trajectory_ids)
    returns = np.asarray(trajectory_scores, dtype=np.float64)
    if ids.ndim != 1 or not (np.issubdtype(ids.dtype, np.integer) or ids.size == 0):
        raise SuperbError(
            f"trajectory_ids must be a 1-D integer array, got {ids.dtype} {ids.shape}"
        )
    if returns.ndim != 1 or not np.isfinite(returns).all():
        raise SuperbError("trajectory_scores must be a 1-D array of finite numbers")
    if ids.size and (ids.min() < 0 or ids.max() >= returns.shape[0]):
        raise SuperbError(
            f"trajectory_ids must lie in [0, {returns.shape[0]}), found {ids.min()}..{ids.max()}"
        )
    if not (is_real(fraction) and 0 < fraction <= 1):
        raise SuperbError(f"fraction must be in (0, 1], got {fraction!r}")
    ids = ids.astype(np.int64, copy=False)
    present = np.flatnonzero(np.bincount(ids, minlength=returns.shape[0]) > 0)
    if present.size == 0:
        return np.zeros(ids.shape, dtype=bool)
    # round() first so that e.g. 0.1 * 30 = 3.0000000000000004 keeps 3, not 4
    keep = max(1, math.ceil(round(fraction * present.size, 9)))
    order = present[np.argsort(-returns[present], kind="stable")]
    kept = np.zeros(returns.shape[0], dtype=bool)
    kept[order[:keep]] = True
    return kept[ids]


def train_policy(
    observations: np.ndarray,
    actions: np.ndarray,
    returns: np.ndarray | None,
    config: PolicyConfig,
    seed: int,
    *,
    trajectory_ids: np.ndarray | None = None,
    trajectory_scores: np.ndarray | None = None,
    progress: bool = False,
    on_epoch: Callable[[int, PolicyModel], None] | None = None,
    every: int = 0,
    log: Callable[[int, dict[str, float]], None] | None = None,
    checkpoint: TrainingCheckpoint | None = None,
) -> PolicyModel:
    """Fit p(a | s, g) by maximum likelihood (or MSE) on the steps ``(s, a, g)``.

    ``observations`` (N, obs_dim), ``actions`` (N, act_dim), ``returns`` (N,) the per-step
    return label (unused and may be None when ``config.conditioned`` is False). With
    ``config.filter_top_fraction`` set, ``trajectory_ids``/``trajectory_scores`` select the
    steps to train on (:func:`top_fraction_mask`), and normalisation statistics are those of
    the selected steps. ``log(epoch, {"loss": mean minibatch loss})`` is called after every
    epoch (NLL per sample summed over action dimensions for ``gaussian``, mean squared error
    for ``mse``). With ``every > 0``, ``on_epoch(epochs_done, model_so_far)`` is called every
    ``every`` epochs (for periodic evaluation); it must not keep the model beyond the call.
    With ``checkpoint``, training state is saved between epochs and a stopped run continues
    (:func:`superb.common.resumable.run_chunks`; keep the evaluations in its notes).
    """
    if not isinstance(config, PolicyConfig):
        raise SuperbError(f"config must be a PolicyConfig, got {type(config).__name__}")
    if not is_int(seed):
        raise SuperbError(f"seed must be an int, got {seed!r}")
    obs = finite_float_array("observations", observations, 2)
    acts = finite_float_array("actions", actions, 2)
    n = obs.shape[0]
    if acts.shape[0] != n:
        raise SuperbError(f"actions have {acts.shape[0]} rows, observations {n}")
    if n == 0 or obs.shape[1] == 0 or acts.shape[1] == 0:
        raise SuperbError(f"empty training data: observations {obs.shape}, actions {acts.shape}")
    if config.conditioned or returns is not None:
        if returns is None:
            raise SuperbError("a conditioned policy needs the per-step returns")
        rets = finite_float_array("returns", returns, 1)
        if rets.shape[0] != n:
            raise SuperbError(f"returns have {rets.shape[0]} entries, observations {n}")
    else:
        rets = np.zeros(n)

    if config.filter_top_fraction is not None:
        if trajectory_ids is None or trajectory_scores is None:
            raise SuperbError("filter_top_fraction needs trajectory_ids and trajectory_scores")
        if np.shape(trajectory_ids) != (n,):
            raise SuperbError(
                f"trajectory_ids must have shape ({n},), got {np.shape(trajectory_ids)}"
            )
        keep = top_fraction_mask(trajectory_ids, trajectory_scores, config.filter_top_fraction)
        obs, acts, rets = obs[keep], acts[keep], rets[keep]
        n = obs.shape[0]

    # normalize_inputs=False: RvS-R as published, raw states and labels
    obs_mean, obs_std = mean_std(obs, config.normalize_inputs)
    ret_mean, ret_std = mean_std(rets[:, None], config.normalize_inputs)
    stats = {
        "obs_mean": jnp.asarray(obs_mean, jnp.float32),
        "obs_std": jnp.asarray(obs_std, jnp.float32),
        "ret_mean": jnp.asarray(ret_mean[0], jnp.float32),
        "ret_std": jnp.asarray(ret_std[0], jnp.float32),
    }
    inputs = _policy_inputs_jit(
        *stats.values(),
        jnp.asarray(obs, jnp.float32),
        jnp.asarray(rets, jnp.float32),
        conditioned=config.conditioned,
    )
    targets = jnp.asarray(acts, jnp.float32)

    batch_size = min(config.batch_size, n)
    steps = n // batch_size
    init_key, shuffle_key = jax.random.split(jax.random.key(seed))

    def train_chunk(state: TrainState, start: int, length: int) -> tuple[TrainState, Any]:
        assert length == 1  # one chunk is one epoch
        return _train_epoch(
            state,
            inputs,
            targets,
            jax.random.fold_in(shuffle_key, start),
            config=config,
            batch_size=batch_size,
            steps=steps,
        )

    def after_epoch(epochs_done: int, state: TrainState) -> None:
        if on_epoch is not None and every > 0 and epochs_done % every == 0:
            on_epoch(epochs_done, PolicyModel(params=state.params, config=config, **stats))

    state, _ = run_chunks(
        train_chunk,
        create(config, init_key, inputs.shape[1], targets.shape[1]),
        steps=config.epochs,
        chunk_steps=1,
        history_keys=("loss",),
        desc="policy",
        unit="epoch",
        progress=progress,
        postfix=lambda info: {"loss": f"{float(info['loss']):.4f}"},
        log_chunk=log,
        after_chunk=after_epoch,
        checkpoint=checkpoint,
    )
    return PolicyModel(params=state.params, config=config, **stats)


# ---------------------------------------------------------------------------- inference


def _mean_and_log_std(
    model: PolicyModel, observations: jax.Array, targets: jax.Array | None
) -> tuple[jax.Array, jax.Array]:
    config = model.config
    inputs = _policy_inputs(
        model.obs_mean,
        model.obs_std,
        model.ret_mean,
        model.ret_std,
        observations,
        targets,
        config.conditioned,
    )
    mean, _ = _module(config, model.act_dim).apply(model.params, inputs)
    return mean, _log_std(model.params, config)


@jax.jit
def _act(model: PolicyModel, observations: jax.Array, targets: jax.Array | None) -> jax.Array:
    mean, _ = _mean_and_log_std(model, observations, targets)
    bound = model.config.action_bound
    return mean if bound is None else jnp.clip(mean, -bound, bound)


_distribution = jax.jit(_mean_and_log_std)


@jax.jit
def _log_prob(
    model: PolicyModel, observations: jax.Array, actions: jax.Array, targets: jax.Array | None
) -> jax.Array:
    mean, log_std = _mean_and_log_std(model, observations, targets)
    return gaussian_log_prob(mean, log_std, actions)


def _batch_inputs(
    model: PolicyModel, observations: Any, targets: Any
) -> tuple[jax.Array, jax.Array | None, bool]:
    """Validate and convert a batch (or one state); returns (obs, targets, was_single)."""
    obs, single = observation_batch(observations, model.obs_dim)
    if not model.config.conditioned:
        return jnp.asarray(obs), None, single
    if targets is None:
        raise SuperbError("a return-conditioned policy needs target returns")
    tgt = np.asarray(targets, dtype=np.float32)
    if tgt.ndim == 0:
        tgt = np.full(obs.shape[0], tgt, dtype=np.float32)
    if tgt.shape != (obs.shape[0],):
        raise SuperbError(f"targets must have shape ({obs.shape[0]},), got {tgt.shape}")
    return jnp.asarray(obs), jnp.asarray(tgt), single


def act(model: PolicyModel, observations: Any, targets: Any = None) -> np.ndarray:
    """Mean actions for a batch of states ``(B, obs_dim)`` and target returns ``(B,)``.

    A scalar target is used for the whole batch; one state ``(obs_dim,)`` gives one action.
    ``targets`` is ignored by BC policies. The mean is clipped to ``±config.action_bound``.
    """
    obs, tgt, single = _batch_inputs(model, observations, targets)
    actions = np.asarray(_act(model, obs, tgt))
    return actions[0] if single else actions


def sample_actions(
    model: PolicyModel, observations: Any, targets: Any, rng: np.random.Generator
) -> np.ndarray:
    """Actions drawn from the Gaussian p(a | s, g) (then clipped to ``±config.action_bound``).

    ``rng`` supplies the noise, so a seeded generator gives the same actions every run. An
    ``mse`` policy has no distribution to sample and raises :class:`SuperbError`.
    """
    if model.config.loss == "mse":
        raise SuperbError("an mse policy has no action distribution to sample; use mean actions")
    obs, tgt, single = _batch_inputs(model, observations, targets)
    mean, log_std = _distribution(model, obs, tgt)
    std = np.exp(np.asarray(log_std, np.float64))
    actions = sample_gaussian(mean, std, rng, model.config.action_bound)
    return actions[0] if single else actions


def log_prob(
    model: PolicyModel, observations: Any, actions: Any, targets: Any = None
) -> np.ndarray:
    """Log-density of ``actions`` under the (unclipped) Gaussian policy, one per state."""
    obs, tgt, single = _batch_inputs(model, observations, targets)
    acts = np.asarray(actions, dtype=np.float32).reshape(obs.shape[0], -1)
    if acts.shape[1] != model.act_dim:
        raise SuperbError(f"actions must have {model.act_dim} columns, got {np.shape(actions)}")
    values = np.asarray(_log_prob(model, obs, jnp.asarray(acts), tgt))
    return values[0] if single else values


def policy_std(model: PolicyModel) -> np.ndarray:
    """The policy's standard deviation per action dimension (ones for ``mse``)."""
    return np.exp(np.asarray(_log_std(model.params, model.config), dtype=np.float64))


# ---------------------------------------------------------------------------- checkpoints


def save_policy(
    path: str | os.PathLike[str], model: PolicyModel, metadata: dict[str, Any] | None = None
) -> None:
    """Write the model (parameters, normalisation, config) and JSON-able user metadata."""
    fields = ("params", "obs_mean", "obs_std", "ret_mean", "ret_std")
    save_model_file(path, CHECKPOINT_KIND, model, fields, metadata)


def read_policy_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The user metadata stored by :func:`save_policy`."""
    return read_user_metadata(path, CHECKPOINT_KIND)


def _checkpoint_shapes(config: PolicyConfig, obs_dim: int, act_dim: int) -> dict[str, Any]:
    in_dim = obs_dim + int(config.conditioned)
    return {
        "params": lambda: _init_params(config, jax.random.key(0), in_dim, act_dim),
        "obs_mean": (obs_dim,),
        "obs_std": (obs_dim,),
        "ret_mean": (),
        "ret_std": (),
    }


def load_policy(path: str | os.PathLike[str]) -> PolicyModel:
    """Read a policy written by :func:`save_policy`; the file holds everything needed."""
    _, config, arrays = load_model_file(path, CHECKPOINT_KIND, PolicyConfig, _checkpoint_shapes)
    return PolicyModel(config=config, **arrays)
