"""Soft Actor-Critic (Haarnoja et al. 2018), the online learner behind the behaviour policies
this project trains itself (the ant controller of the AntMaze data, the Gym medium/expert
policies).

Pieces, each a pure function over explicit state:

- **Actor**: a tanh-squashed diagonal Gaussian, ``a = tanh(u)``, ``u ~ N(mu(s), sigma(s))``,
  with a state-dependent log-std softly bounded to ``[log_std_min, log_std_max]``. Its
  log-density includes the change of variables,
  ``log pi(a|s) = log N(u) - sum log(1 - tanh(u)^2)`` (:func:`tanh_gaussian_log_prob`, in the
  numerically stable form ``2 (log 2 - u - softplus(-2u))``).
- **Twin critics** ``Q_1, Q_2`` on ``concat(s, a)``, regressed onto the soft Bellman target
  ``y = r + gamma m (min_i Qbar_i(s', a') - alpha log pi(a'|s'))`` with ``a' ~ pi(s')``
  (:func:`soft_bellman_target`); ``m = 0`` on terminal steps, 1 on timeouts.
- **Target critics** ``Qbar <- (1 - tau) Qbar + tau Q`` (Polyak) after every update.
- **Temperature** ``alpha = exp(log_alpha)`` learned so that the policy's entropy tracks
  ``target_entropy = -target_entropy_scale * |A|`` (OGBench's ant setting is 0.5):
  ``L(alpha) = -alpha (log pi + target_entropy)`` with the log-probabilities held fixed.
- **Actor loss** ``E[alpha log pi(a|s) - min_i Q_i(s, a)]``, ``a ~ pi(s)`` reparameterised.

One :func:`update` runs critic, actor, temperature and target steps in that order on one batch.
:func:`train_offline` runs updates as jitted ``lax.scan`` chunks over minibatches drawn from a
fixed transition set (the replay buffer of an online run, or a dataset); the online loop that
steps an environment and fills the buffer lives with the environments that need it.

Defaults are OGBench's settings for its ant controller: 2 x 256 ReLU networks, Adam at 1e-4
for all three parts, batch 256, gamma 0.99, tau 0.005, initial temperature 1. Determinism:
every random number comes from ``seed``; on CPU the same seed and data give bit-identical
parameters.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import partial
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

from superb.common.checks import is_int, is_real
from superb.common.networks import MLP, bounded_log_std
from superb.common.training import scan_updates
from superb.errors import SuperbError

__all__ = [
    "SACConfig",
    "TrainState",
    "act",
    "create",
    "sample_actions",
    "soft_bellman_target",
    "tanh_gaussian_log_prob",
    "train_offline",
    "update",
]


@dataclass(frozen=True)
class SACConfig:
    """SAC hyperparameters (defaults: OGBench's ant-controller settings)."""

    hidden: tuple[int, ...] = (256, 256)
    learning_rate: float = 1e-4  # Adam, for actor, critics and temperature
    batch_size: int = 256
    discount: float = 0.99
    tau: float = 0.005
    init_temperature: float = 1.0
    target_entropy_scale: float = 0.5  # target entropy = -scale * action_dim
    log_std_min: float = -5.0
    log_std_max: float = 2.0
    learn_temperature: bool = True

    def __post_init__(self) -> None:
        hidden = tuple(self.hidden)
        object.__setattr__(self, "hidden", hidden)
        if not hidden or not all(is_int(h) and h > 0 for h in hidden):
            raise SuperbError(f"sac hidden must be positive ints, got {self.hidden!r}")
        if not is_int(self.batch_size) or self.batch_size < 1:
            raise SuperbError(f"sac batch_size must be a positive int, got {self.batch_size!r}")
        for name, low, high in (
            ("learning_rate", 0.0, math.inf),
            ("discount", 0.0, 1.0),
            ("tau", 0.0, 1.0),
            ("init_temperature", 0.0, math.inf),
        ):
            value = getattr(self, name)
            if not (is_real(value) and low < value <= high and math.isfinite(value)):
                raise SuperbError(f"sac {name} must be finite and in ({low}, {high}]: {value!r}")
        if not (is_real(self.target_entropy_scale) and math.isfinite(self.target_entropy_scale)):
            raise SuperbError("sac target_entropy_scale must be a finite number")
        if not self.log_std_min < self.log_std_max:
            raise SuperbError("sac log_std_min must be below log_std_max")

    def to_json(self) -> dict[str, Any]:
        data = dataclasses.asdict(self)
        data["hidden"] = list(self.hidden)
        return data


# ---------------------------------------------------------------------------- networks
class _Actor(nn.Module):
    hidden: tuple[int, ...]
    act_dim: int
    log_std_min: float
    log_std_max: float

    @nn.compact
    def __call__(self, observations: jax.Array) -> tuple[jax.Array, jax.Array]:
        out = MLP(self.hidden, 2 * self.act_dim)(observations)
        mean, raw_log_std = jnp.split(out, 2, axis=-1)
        return mean, bounded_log_std(raw_log_std, self.log_std_min, self.log_std_max)


class _TwinCritic(nn.Module):
    hidden: tuple[int, ...]

    @nn.compact
    def __call__(self, observations: jax.Array, actions: jax.Array) -> jax.Array:
        x = jnp.concatenate([observations, actions], axis=-1)
        q1 = MLP(self.hidden, 1, name="q1")(x)[..., 0]
        q2 = MLP(self.hidden, 1, name="q2")(x)[..., 0]
        return jnp.stack([q1, q2])  # (2, B)


def _actor(config: SACConfig, act_dim: int) -> _Actor:
    return _Actor(config.hidden, act_dim, config.log_std_min, config.log_std_max)


def _critic(config: SACConfig) -> _TwinCritic:
    return _TwinCritic(config.hidden)


def tanh_gaussian_log_prob(mean: jax.Array, log_std: jax.Array, pre_tanh: jax.Array) -> jax.Array:
    """``log pi(tanh(u))`` for ``u ~ N(mean, exp(log_std))``, summed over the action axis."""
    z = (pre_tanh - mean) * jnp.exp(-log_std)
    gaussian = -jnp.sum(0.5 * z * z + log_std + 0.5 * math.log(2 * math.pi), axis=-1)
    log_det = jnp.sum(2.0 * (math.log(2.0) - pre_tanh - jax.nn.softplus(-2.0 * pre_tanh)), -1)
    return gaussian - log_det


def _sample(
    params: Any, config: SACConfig, act_dim: int, observations: jax.Array, key: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Reparameterised actions ``(B, A)`` in (-1, 1) and their log-probabilities ``(B,)``."""
    mean, log_std = _actor(config, act_dim).apply(params, observations)
    u = mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape)
    return jnp.tanh(u), tanh_gaussian_log_prob(mean, log_std, u)


def soft_bellman_target(
    rewards: jax.Array,
    masks: jax.Array,
    next_q: jax.Array,
    next_log_probs: jax.Array,
    alpha: jax.Array | float,
    discount: float,
) -> jax.Array:
    """``r + discount * m * (min over critics of next_q - alpha * log pi(a'|s'))``;
    ``next_q`` is ``(critics, B)``."""
    return rewards + discount * masks * (jnp.min(next_q, axis=0) - alpha * next_log_probs)


# ---------------------------------------------------------------------------- state
@struct.dataclass
class TrainState:
    actor: Any
    critic: Any
    target_critic: Any
    log_alpha: jax.Array
    actor_opt: Any
    critic_opt: Any
    alpha_opt: Any
    key: jax.Array
    obs_dim: int = struct.field(pytree_node=False)
    act_dim: int = struct.field(pytree_node=False)


def create(config: SACConfig, obs_dim: int, act_dim: int, seed: int) -> TrainState:
    """Fresh parameters (target critics a copy of the critics) and optimiser states."""
    if not (is_int(obs_dim) and obs_dim > 0 and is_int(act_dim) and act_dim > 0):
        raise SuperbError(f"sac needs positive obs_dim and act_dim, got {obs_dim}, {act_dim}")
    key, actor_key, critic_key = jax.random.split(jax.random.key(int(seed)), 3)
    obs = jnp.zeros((1, obs_dim), jnp.float32)
    actor = _actor(config, act_dim).init(actor_key, obs)
    critic = _critic(config).init(critic_key, obs, jnp.zeros((1, act_dim), jnp.float32))
    log_alpha = jnp.asarray(math.log(config.init_temperature), jnp.float32)
    tx = optax.adam(config.learning_rate)
    return TrainState(
        actor=actor,
        critic=critic,
        target_critic=jax.tree.map(jnp.copy, critic),
        log_alpha=log_alpha,
        actor_opt=tx.init(actor),
        critic_opt=tx.init(critic),
        alpha_opt=tx.init(log_alpha),
        key=key,
        obs_dim=obs_dim,
        act_dim=act_dim,
    )


# ---------------------------------------------------------------------------- update
@partial(jax.jit, static_argnames=("config",))
def update(
    state: TrainState, batch: dict[str, jax.Array], config: SACConfig
) -> tuple[TrainState, dict[str, jax.Array]]:
    """One SAC update on ``batch`` (observations, actions, rewards, masks, next_observations):
    critic, actor, temperature, then the Polyak step; returns the new state and diagnostics."""
    tx = optax.adam(config.learning_rate)
    key, next_key, actor_key = jax.random.split(state.key, 3)
    alpha = jnp.exp(state.log_alpha)
    critic_net = _critic(config)

    next_actions, next_log_probs = _sample(
        state.actor, config, state.act_dim, batch["next_observations"], next_key
    )
    next_q = critic_net.apply(state.target_critic, batch["next_observations"], next_actions)
    target = soft_bellman_target(
        batch["rewards"], batch["masks"], next_q, next_log_probs, alpha, config.discount
    )

    def critic_loss(params: Any) -> jax.Array:
        q = critic_net.apply(params, batch["observations"], batch["actions"])
        return jnp.mean(jnp.sum((q - target[None]) ** 2, axis=0))

    c_loss, grads = jax.value_and_grad(critic_loss)(state.critic)
    updates, critic_opt = tx.update(grads, state.critic_opt, state.critic)
    critic = optax.apply_updates(state.critic, updates)

    def actor_loss(params: Any) -> tuple[jax.Array, jax.Array]:
        actions, log_probs = _sample(
            params, config, state.act_dim, batch["observations"], actor_key
        )
        q = critic_net.apply(critic, batch["observations"], actions)
        return jnp.mean(alpha * log_probs - jnp.min(q, axis=0)), log_probs

    (a_loss, log_probs), grads = jax.value_and_grad(actor_loss, has_aux=True)(state.actor)
    updates, actor_opt = tx.update(grads, state.actor_opt, state.actor)
    actor = optax.apply_updates(state.actor, updates)

    target_entropy = -config.target_entropy_scale * state.act_dim
    entropy_gap = jax.lax.stop_gradient(jnp.mean(log_probs) + target_entropy)

    def alpha_loss(log_alpha: jax.Array) -> jax.Array:
        return -jnp.exp(log_alpha) * entropy_gap

    t_loss, grad = jax.value_and_grad(alpha_loss)(state.log_alpha)
    if config.learn_temperature:
        step, alpha_opt = tx.update(grad, state.alpha_opt, state.log_alpha)
        log_alpha = optax.apply_updates(state.log_alpha, step)
    else:
        log_alpha, alpha_opt = state.log_alpha, state.alpha_opt
    target_critic = optax.incremental_update(critic, state.target_critic, config.tau)
    info = {
        "critic_loss": c_loss,
        "actor_loss": a_loss,
        "temperature_loss": t_loss,
        "alpha": alpha,
        "entropy": -jnp.mean(log_probs),
        "q_mean": jnp.mean(target),
    }
    new = state.replace(
        actor=actor,
        critic=critic,
        target_critic=target_critic,
        log_alpha=log_alpha,
        actor_opt=actor_opt,
        critic_opt=critic_opt,
        alpha_opt=alpha_opt,
        key=key,
    )
    return new, info


_BATCH_KEYS = ("observations", "actions", "rewards", "masks", "next_observations")


@partial(jax.jit, static_argnames=("config",))
def _chunk(
    state: TrainState, data: dict[str, jax.Array], indices: jax.Array, config: SACConfig
) -> tuple[TrainState, dict[str, jax.Array]]:
    def step(state: TrainState, idx: jax.Array) -> tuple[TrainState, dict[str, jax.Array]]:
        return update(state, {k: data[k][idx] for k in _BATCH_KEYS}, config)

    return scan_updates(step, state, indices)


def train_offline(
    state: TrainState,
    transitions: dict[str, np.ndarray],
    config: SACConfig,
    updates: int,
    seed: int,
    *,
    chunk: int = 1000,
    size: int | None = None,
) -> tuple[TrainState, list[dict[str, float]]]:
    """``updates`` SAC updates on minibatches drawn uniformly (with replacement) from
    ``transitions`` (the :data:`_BATCH_KEYS` arrays, leading axis = transition), ``chunk``
    updates per jitted scan; the per-chunk mean diagnostics.

    ``size`` uses only the first ``size`` transitions: a replay buffer passed at its full
    capacity keeps one array shape, so the scan compiles once while the buffer fills.
    """
    missing = [k for k in _BATCH_KEYS if k not in transitions]
    if missing:
        raise SuperbError(f"transitions lack {', '.join(missing)}")
    n = len(transitions["rewards"]) if size is None else int(size)
    if not 0 < n <= len(transitions["rewards"]):
        raise SuperbError(f"train_offline needs 1..{len(transitions['rewards'])} transitions")
    data = {k: jnp.asarray(transitions[k], jnp.float32) for k in _BATCH_KEYS}
    rng = np.random.default_rng(seed)
    history = []
    done = 0
    while done < updates:
        size = min(chunk, updates - done)
        indices = jnp.asarray(rng.integers(0, n, size=(size, config.batch_size)))
        state, info = _chunk(state, data, indices, config)
        history.append({k: float(v) for k, v in info.items()})
        done += size
    return state, history


# ---------------------------------------------------------------------------- acting
@partial(jax.jit, static_argnames=("config", "act_dim"))
def _mean_action(params: Any, observations: jax.Array, config: SACConfig, act_dim: int) -> Any:
    mean, _ = _actor(config, act_dim).apply(params, observations)
    return jnp.tanh(mean)


def act(state: TrainState, observations: np.ndarray, config: SACConfig) -> np.ndarray:
    """The deterministic action ``tanh(mu(s))`` for ``(B, obs_dim)`` observations."""
    obs = jnp.asarray(np.asarray(observations, np.float32).reshape(-1, state.obs_dim))
    return np.asarray(_mean_action(state.actor, obs, config, state.act_dim))


@partial(jax.jit, static_argnames=("config", "act_dim"))
def _sampled(
    params: Any, observations: jax.Array, key: jax.Array, config: SACConfig, act_dim: int
) -> Any:
    return _sample(params, config, act_dim, observations, key)[0]


def sample_actions(
    state: TrainState, observations: np.ndarray, config: SACConfig, key: jax.Array
) -> np.ndarray:
    """Actions drawn from the tanh-Gaussian policy (as data collection uses them)."""
    obs = jnp.asarray(np.asarray(observations, np.float32).reshape(-1, state.obs_dim))
    return np.asarray(_sampled(state.actor, obs, key, config, state.act_dim))
