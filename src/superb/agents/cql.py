"""Conservative Q-Learning (CQL), the conservative value-based offline RL baseline.

Kumar, Zhou, Tucker, Levine (2020), "Conservative Q-Learning for Offline Reinforcement
Learning", with the settings of the CORL reimplementation (Tarasov et al. 2022). CQL is SAC
(:mod:`superb.agents.sac`) with a penalty that pushes the critics down at actions the data
does not take and up at the data's actions. Trained on transitions ``(s, a, r, s', m)``
(``m`` the bootstrap mask):

- **Actor** a tanh-squashed diagonal Gaussian, ``a = tanh(u)``, ``u ~ N(mu(s), sigma(s))``,
  its log-density with the change of variables
  (:func:`superb.agents.sac.tanh_gaussian_log_prob`). Loss
  ``L_pi = E[alpha log pi(a~|s) - min_i Q_i(s, a~)]``, ``a~ ~ pi(s)`` reparameterised.
- **Temperature** ``alpha = exp(log_alpha)`` learned towards the target entropy ``-|A|``:
  ``L(log_alpha) = -log_alpha (E log pi(a~|s) - |A|)`` with the log-probabilities fixed
  (CORL's form: the loss is linear in ``log_alpha``, not in ``alpha`` as the project's SAC).
- **Twin critics** ``Q_1, Q_2`` on ``concat(s, a)``. Critic ``i`` minimises
  ``E[(Q_i(s, a) - y)^2] + w (P_i - g)``, the mean squared TD error (no 1/2, as CORL's
  ``mse_loss``; the two critics' losses are summed) plus the CQL(H) penalty
  ``P_i = E_s[T logsumexp_k((Q_i(s, a_k) - log q(a_k)) / T) - Q_i(s, a)]`` over ``3 n``
  sampled actions ``a_k`` (:func:`cql_penalty`): ``n`` uniform in ``[-1, 1]^A`` with density
  ``q = 0.5^A``, ``n`` from ``pi(.|s)`` and ``n`` from ``pi(.|s')``, each with its policy
  log-density (importance sampling, CORL's ``cql_importance_sample=True``); ``T = 1``
  (``cql_temperature``), ``n = 10`` (``cql_n_actions``). The policy samples and their
  densities are constants to the critic.
- **TD target** ``y = r + gamma m max_k min_j Qbar_j(s', a'_k)`` with ``a'_k ~ pi(s')``
  (:func:`td_target`): one sample (``backup="single"``) or the max over
  ``backup_n_actions`` samples (``backup="max"``, CORL's ``cql_max_target_backup``). No
  entropy term in the target (CORL's default ``backup_entropy=False``).
- **Penalty weight** ``w``: ``cql_alpha`` (fixed, ``g = 0``), or with ``lagrange=True``
  ``w = alpha' cql_alpha`` and ``g = target_action_gap``, where
  ``alpha' = clip(exp(log_alpha'), 0, 1e6)`` is learned by dual ascent: it maximises
  ``alpha' cql_alpha (mean_i P_i - g)`` (the penalties fixed), so it grows while the
  penalty exceeds the gap and shrinks below it.
- **Target critics** ``Qbar <- (1 - tau) Qbar + tau Q`` (Polyak, ``tau = 0.005``) after
  every update, starting as a copy of the critics.

One update computes every loss from the parameters before the update and then steps all of
them (actor, temperature, critics, ``alpha'``), as CORL's (which builds all losses before any
optimiser step): the actor's loss sees the old critics, the critics' target and CQL samples
come from the old actor, and the actor loss uses the old temperature.

Masks. ``m = 0`` on terminal steps and ``m = 1`` elsewhere, *including timeouts*
(:func:`train_cql_on` builds successors with :meth:`Trajectories.successor_observations`).
Rewards are used as given: for AntMaze the caller applies CORL's ``10 r - 5`` to the raw 0/1
rewards (:func:`sparse_goal_rewards`); Gym locomotion rewards are used unscaled (CORL).

Choices, with CORL's settings unless stated:

- Networks: ReLU MLPs, initialised as CORL's ``init_module_weights``: the
  critics' hidden kernels orthogonal at scale ``sqrt(2)`` and their output layer orthogonal
  at ``1e-2`` (``orthogonal_init=True``); the actor's hidden kernels PyTorch's ``nn.Linear``
  default (uniform ``+-1/sqrt(fan_in)``; CORL never passes the flag to its actor) and its
  output layer Xavier-uniform at gain ``1e-2``; every bias zero (CORL's actor keeps
  PyTorch's uniform hidden biases, a difference left here). Actor ``3 x 256``; critics
  ``5 x 256`` for AntMaze and ``3 x 256`` for Gym (CORL builds its second AntMaze critic at
  3 x 256, an oversight not copied).
- Actor head: the network outputs ``(mu, raw)``; ``log sigma`` is
  ``bounded_log_std(raw + log_std_offset, log_std_min, log_std_max)`` with offset -1 and
  bounds ``[-20, 2]`` (CORL's clamp, applied here by the project's soft bound). CORL's
  learnable scalar multiplier and offset on ``raw`` are a fixed offset here (the output
  layer's weights and biases already give that freedom). The deterministic action is
  ``tanh(mu(s))``.
- Optimisers: Adam; the actor and the temperature at ``actor_learning_rate``, the critics
  and ``alpha'`` at ``critic_learning_rate`` (CORL's pairing). No behaviour-cloning warm-up
  (CORL's ``bc_steps = 0``). Each state's penalty term is clipped below at
  ``penalty_clip_min`` before the mean (CORL's AntMaze ``cql_clip_diff_min = -200``; Gym: no
  clip), in the critics' loss and in ``alpha'``'s. Initial temperature 1 and ``alpha' = e``
  (CORL's ``log_alpha_prime = 1``). Optimiser states are not saved.
- Observations are used as they are for AntMaze (CORL's ``normalize=false``) and
  normalised by the dataset's mean and standard deviation for Gym
  (``normalize_observations``, CORL's ``normalize=true``); a feature with a spread below
  1e-6 is centred only. Actions are not normalised; the action space is ``[-1, 1]`` per
  dimension and dataset actions outside it (by more than 1e-4) are rejected.
- Minibatches of ``batch_size = 256`` transitions are drawn uniformly *with replacement*; the
  indices of update ``t`` come from ``fold_in(key, t)``, the actions sampled inside an update
  from a key carried (and split) in the train state, so neither depends on how the updates
  are grouped. ``chunk_steps`` updates run inside one jitted ``jax.lax.scan``;
  ``model.history`` holds the mean of each diagnostic over each chunk. ``cql_alpha`` and
  ``target_action_gap`` enter the compiled update as traced numbers and ``steps`` not at all,
  so runs that differ only in those (an alpha sweep, the alpha = 0 ablation) compile once.
- Determinism: every random number comes from ``seed``; on CPU the same seed, data and config
  give bit-identical parameters.

Presets (:func:`cql_preset`): ``"paper"`` is CORL's AntMaze configuration (Lagrange with gap
0.8, ``cql_alpha`` 5, max-target backup, critics 5 x 256, actor lr 1e-4, 1M updates);
``"paper-locomotion"`` its Gym one (``cql_alpha`` 10, no Lagrange, single-sample backup,
critics 3 x 256, actor lr 3e-5, observations normalised, no penalty clip);
``"paper-pointmaze"`` its maze2d one (as Gym's but Lagrange with gap 5, rewards ``r - 1``);
``"quick"`` is ``paper`` at CPU size (2 x 256 networks, 4 samples per source, 50k updates),
``"quick-locomotion"`` and ``"quick-pointmaze"`` the other two at that size.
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

from superb.agents.sac import tanh_gaussian_log_prob
from superb.common.checkpoint import (
    load_history,
    load_model_file,
    read_user_metadata,
    save_model_file,
)
from superb.common.checks import (
    check_real,
    finite_float_array,
    is_int,
    is_real,
    observation_batch,
    transition_batch,
)
from superb.common.networks import MLP, ORTHOGONAL, bounded_log_std, sample_gaussian
from superb.common.normalization import mean_std
from superb.common.resumable import TrainingCheckpoint, run_chunks, stacked_history
from superb.common.training import scan_updates
from superb.data import Trajectories
from superb.errors import SuperbError

__all__ = [
    "BACKUPS",
    "HISTORY_KEYS",
    "CQLConfig",
    "CQLModel",
    "TrainState",
    "act",
    "cql_penalty",
    "cql_preset",
    "create",
    "load_cql",
    "q_value",
    "read_cql_metadata",
    "sample_actions",
    "save_cql",
    "sparse_goal_rewards",
    "td_target",
    "train_cql",
    "train_cql_on",
    "update",
    "with_run_discount",
]

CHECKPOINT_KIND = "superb-cql-v1"
PRESETS: tuple[str, ...] = (
    "paper",
    "paper-locomotion",
    "paper-pointmaze",
    "quick",
    "quick-locomotion",
    "quick-pointmaze",
)
BACKUPS: tuple[str, ...] = ("single", "max")
ALPHA_PRIME_MAX = 1e6  # clip of the Lagrange multiplier exp(log_alpha')
INIT_LOG_ALPHA_PRIME = 1.0  # CORL's Scalar(1.0): alpha' starts at e
# CORL's initialisation: critics orthogonal (sqrt 2) with an output layer at gain 1e-2; the
# actor's hidden layers keep PyTorch's nn.Linear default (uniform +-1/sqrt(fan_in)), its
# output layer Xavier-uniform at gain 1e-2. Small outputs: Q and the action start near 0.
CRITIC_OUT_INIT = nn.initializers.orthogonal(1e-2)
TORCH_LINEAR_INIT = nn.initializers.variance_scaling(1.0 / 3.0, "fan_in", "uniform")
ACTOR_OUT_INIT = nn.initializers.variance_scaling(1e-4, "fan_avg", "uniform")
# Per-chunk diagnostics (means over the chunk's updates), in model.history.
HISTORY_KEYS: tuple[str, ...] = (
    "critic_loss",  # sum over critics of TD error + w (penalty - gap), before the update
    "td_loss",  # sum over critics of the mean squared TD error
    "cql_penalty",  # P: logsumexp over sampled actions minus Q at the data, mean of critics
    "cql_alpha",  # w, the penalty's weight: alpha' * cql_alpha (Lagrange) or cql_alpha
    "actor_loss",  # alpha log pi - min Q at the actor's samples
    "temperature",  # the entropy temperature alpha used by the update
    "entropy",  # -mean log pi(a~|s) of the actor's samples
    "q_mean",  # mean min(Q1, Q2)(s, a) of the online critics at the data's actions
)
_ACTION_SLACK = 1e-4  # dataset actions may exceed [-1, 1] by this much (float rounding)


# ---------------------------------------------------------------------------- configuration


@dataclass(frozen=True)
class CQLConfig:
    """Hyperparameters of CQL (defaults: CORL's AntMaze settings, 1M updates, but no penalty
    floor: a new field's default is the behaviour runs made before it had; the presets set
    CORL's)."""

    actor_hidden: tuple[int, ...] = (256, 256, 256)
    critic_hidden: tuple[int, ...] = (256, 256, 256, 256, 256)  # Gym: 3 x 256
    actor_learning_rate: float = 1e-4  # Adam, actor and temperature (Gym: 3e-5)
    critic_learning_rate: float = 3e-4  # Adam, critics and the Lagrange multiplier
    batch_size: int = 256
    steps: int = 1_000_000  # gradient updates in total
    # None: the discount of the run's labels (resolved by the caller, see with_run_discount)
    discount: float | None = 0.99
    tau: float = 0.005  # Polyak rate of the target critics
    cql_alpha: float = 5.0  # penalty weight (Gym: 10); the scale of alpha' with Lagrange
    cql_n_actions: int = 10  # n: samples per source (uniform, pi(s), pi(s')) of the penalty
    cql_temperature: float = 1.0  # T of the logsumexp
    lagrange: bool = True  # learn alpha' so that the penalty tracks target_action_gap
    target_action_gap: float = 0.8  # g (used only with lagrange)
    backup: str = "max"  # "max": max over backup_n_actions samples of pi(s'); "single"
    backup_n_actions: int = 10
    init_temperature: float = 1.0  # initial entropy temperature alpha
    log_std_min: float = -20.0
    log_std_max: float = 2.0
    log_std_offset: float = -1.0  # added to the raw log-std output before the bound
    normalize_observations: bool = False  # CORL's AntMaze normalize=false (Gym: true)
    # each state's penalty term (logsumexp - Q at the data) clipped below at this before the
    # mean (CORL's AntMaze cql_clip_diff_min = -200, set by the presets); None: no clip (CORL's
    # Gym, and runs made before the field existed)
    penalty_clip_min: float | None = None
    # sparse goal tasks' raw 0/1 rewards r become reward_scale * r + reward_bias (CORL's
    # names: AntMaze 10 r - 5; the point-maze presets r - 1, maze2d's Q-values up to a
    # constant, see sparse_goal_rewards); dense rewards (Gym) are used as they are
    reward_scale: float = 10.0
    reward_bias: float = -5.0
    chunk_steps: int = 5000  # updates per jitted lax.scan

    def __post_init__(self) -> None:
        for name in ("actor_hidden", "critic_hidden"):
            hidden = getattr(self, name)
            if isinstance(hidden, list):  # configs read from JSON/YAML hold lists
                hidden = tuple(hidden)
                object.__setattr__(self, name, hidden)
            if not isinstance(hidden, tuple) or not all(is_int(h) and h > 0 for h in hidden):
                raise SuperbError(f"cql {name} must be a tuple of positive ints, got {hidden!r}")
        for name in ("actor_learning_rate", "critic_learning_rate", "cql_temperature"):
            check_real(f"cql {name}", getattr(self, name), 0.0, math.inf, low_open=True)
        check_real("cql init_temperature", self.init_temperature, 0.0, math.inf, low_open=True)
        for name in ("batch_size", "steps", "chunk_steps", "cql_n_actions", "backup_n_actions"):
            value = getattr(self, name)
            if not is_int(value) or value < 1:
                raise SuperbError(f"cql {name} must be a positive int, got {value!r}")
        if self.discount is not None:
            check_real("cql discount", self.discount, 0.0, 1.0, high_open=True)
        if self.penalty_clip_min is not None:
            check_real("cql penalty_clip_min", self.penalty_clip_min, -math.inf, math.inf)
        check_real("cql tau", self.tau, 0.0, 1.0, low_open=True)
        check_real("cql cql_alpha", self.cql_alpha, 0.0, math.inf)
        check_real("cql target_action_gap", self.target_action_gap, -math.inf, math.inf)
        check_real("cql log_std_offset", self.log_std_offset, -math.inf, math.inf)
        check_real("cql reward_scale", self.reward_scale, 0.0, math.inf, low_open=True)
        check_real("cql reward_bias", self.reward_bias, -math.inf, math.inf)
        for name in ("lagrange", "normalize_observations"):
            if not isinstance(getattr(self, name), bool):
                raise SuperbError(f"cql {name} must be a bool, got {getattr(self, name)!r}")
        if self.backup not in BACKUPS:
            raise SuperbError(f"cql backup must be one of {BACKUPS}, got {self.backup!r}")
        low, high = self.log_std_min, self.log_std_max
        if not (is_real(low) and is_real(high) and math.isfinite(low + high) and low < high):
            raise SuperbError(
                f"cql log_std_min < log_std_max must be finite, got {low!r}, {high!r}"
            )

    def to_json(self) -> dict[str, Any]:
        """A JSON-able dict; ``CQLConfig(**d)`` restores it."""
        data = dataclasses.asdict(self)
        data["actor_hidden"] = list(self.actor_hidden)
        data["critic_hidden"] = list(self.critic_hidden)
        return data


def cql_preset(name: str) -> CQLConfig:
    """A named configuration.

    - ``"paper"``: CORL's AntMaze settings (Lagrange, gap 0.8, ``cql_alpha`` 5, max-target
      backup over 10 actions, actor 3 x 256, critics 5 x 256, actor lr 1e-4, critic lr 3e-4,
      batch 256, discount 0.99, 1M updates). Rewards: ``10 r - 5`` (:func:`sparse_goal_rewards`).
    - ``"paper-locomotion"``: CORL's Gym settings (``cql_alpha`` 10, no Lagrange,
      single-sample backup, critics 3 x 256, actor lr 3e-5), otherwise as ``paper``.
    - ``"quick"``: CPU-sized: actor and twin critics 2 x 256, 4 samples per source for the
      penalty and 4 for the max backup, 50_000 updates (chunks of 5000); otherwise as
      ``paper``, CORL's discount 0.99 included, not the run's label discount: the Lagrange
      gap 0.8 is in Q's units, and a discount of 0.997 would make Q's scale about 3x CORL's.
      ``paper``'s update costs about 29 GFLOP of matmuls (31 critic evaluations per
      transition through 5 x 256 twin critics), the quick update 3.5 GFLOP
      (``benchmarks/cql_throughput.py --preset quick``; timings in docs/baselines.md). Not
      tuned on any task: a CPU-size stand-in; the paper presets are for GPUs.
    - ``"quick-locomotion"``: ``paper-locomotion`` at ``quick``'s sizes (the ``quick-gym``
      run preset's CQL).
    - ``"paper-pointmaze"``: CORL's maze2d settings, its CQL for 2-D point mazes (Lagrange
      with gap 5, ``cql_alpha`` 10, single-sample backup, critics 3 x 256, actor lr 3e-5,
      observations normalised, no penalty clip), with rewards ``r - 1`` (see
      :func:`sparse_goal_rewards`). AntMaze's gap 0.8 cannot be met with 2-D actions: a
      critic flat in the action already has a penalty of about ``log(n 2^A)``, 2.8 for
      ``A = 2, n = 4`` against 7.8 for the ant's ``A = 8, n = 10``, and the policy's own
      samples keep it above 2 (measured: 2.0-2.3 at 25k-35k updates), so ``alpha'`` rose
      to 3.7e6 and the TD error grew from 22 to 690 on the point maze.
    - ``"quick-pointmaze"``: ``paper-pointmaze`` at ``quick``'s sizes (the ``quick`` run
      preset's CQL; the ``quick-antmaze`` presets keep ``quick``).
    """
    if name == "paper":
        return CQLConfig(penalty_clip_min=-200.0)
    if name == "paper-locomotion":
        return CQLConfig(
            critic_hidden=(256, 256, 256),
            actor_learning_rate=3e-5,
            cql_alpha=10.0,
            lagrange=False,
            backup="single",
            normalize_observations=True,
            penalty_clip_min=None,
        )
    if name == "paper-pointmaze":
        return CQLConfig(
            critic_hidden=(256, 256, 256),
            actor_learning_rate=3e-5,
            cql_alpha=10.0,
            target_action_gap=5.0,
            backup="single",
            normalize_observations=True,
            penalty_clip_min=None,
            reward_scale=1.0,
            reward_bias=-1.0,
        )
    if name in ("quick", "quick-locomotion", "quick-pointmaze"):
        base = cql_preset(name.replace("quick", "paper", 1))  # the same form, paper-sized
        return dataclasses.replace(
            base,
            actor_hidden=(256, 256),
            critic_hidden=(256, 256),
            cql_n_actions=4,
            backup_n_actions=4,
            steps=50_000,
            chunk_steps=5000,
        )
    raise SuperbError(f"unknown cql preset {name!r} (choose from {PRESETS})")


def with_run_discount(config: CQLConfig, label_gamma: float) -> CQLConfig:
    """``config`` with ``discount=None`` resolved to the run's label discount.

    A label discount of 1 (undiscounted Gym labels) is not a valid CQL discount; 0.99, CORL's,
    is used then.
    """
    if config.discount is not None:
        return config
    return dataclasses.replace(config, discount=label_gamma if label_gamma < 1.0 else 0.99)


def sparse_goal_rewards(rewards: Any, scale: float = 10.0, bias: float = -5.0) -> np.ndarray:
    """``scale r + bias`` of a sparse goal task's raw 0/1 rewards (float64): CORL's
    ``reward_scale`` and ``reward_bias``, ``10 r - 5`` for AntMaze (the defaults).

    The point-maze presets use ``r - 1``. CORL's maze2d CQL reads D4RL's maze2d rewards
    unchanged: 1 on every step at the goal, no terminal, so ``Q = 100 gamma^k`` at ``k``
    steps from it (gamma 0.99). The point mazes here end at the goal (OGBench's success
    terminal), where ``r - 1`` gives ``Q = 100 gamma^k - 100``: the same values shifted by a
    constant, to which the penalty and the Lagrange gap are blind.

    Rewards other than 0 and 1 are refused (they are not raw sparse rewards, e.g. already
    transformed).
    """
    r = finite_float_array("rewards", rewards, 1)
    if not np.isin(r, (0.0, 1.0)).all():
        raise SuperbError("sparse goal rewards must be the raw 0/1 rewards")
    return scale * r + bias


# ---------------------------------------------------------------------------- networks


class _TwinCritic(nn.Module):
    hidden: tuple[int, ...]

    @nn.compact
    def __call__(self, observations: jax.Array, actions: jax.Array) -> jax.Array:
        """``(2, ...)``: both critics' Q-values for inputs of any leading shape."""
        x = jnp.concatenate([observations, actions], axis=-1)
        q1 = MLP(self.hidden, 1, ORTHOGONAL, CRITIC_OUT_INIT, name="q1")(x)[..., 0]
        q2 = MLP(self.hidden, 1, ORTHOGONAL, CRITIC_OUT_INIT, name="q2")(x)[..., 0]
        return jnp.stack([q1, q2])


class _Actor(nn.Module):
    """Pre-tanh Gaussian: ``(mean, log_std)`` with a state-dependent, softly bounded log-std."""

    hidden: tuple[int, ...]
    act_dim: int
    log_std_min: float
    log_std_max: float
    log_std_offset: float

    @nn.compact
    def __call__(self, observations: jax.Array) -> tuple[jax.Array, jax.Array]:
        trunk = MLP(self.hidden, 2 * self.act_dim, TORCH_LINEAR_INIT, ACTOR_OUT_INIT, name="trunk")
        out = trunk(observations)
        mean, raw = jnp.split(out, 2, axis=-1)
        log_std = bounded_log_std(raw + self.log_std_offset, self.log_std_min, self.log_std_max)
        return mean, log_std


def _actor(config: CQLConfig, act_dim: int) -> _Actor:
    return _Actor(
        hidden=config.actor_hidden,
        act_dim=act_dim,
        log_std_min=config.log_std_min,
        log_std_max=config.log_std_max,
        log_std_offset=config.log_std_offset,
    )


def _critic(config: CQLConfig) -> _TwinCritic:
    return _TwinCritic(hidden=config.critic_hidden)


def _init_params(config: CQLConfig, key: jax.Array, obs_dim: int, act_dim: int) -> dict[str, Any]:
    """Actor, twin critic, target critic (a copy), log temperature and log alpha'."""
    actor_key, critic_key = jax.random.split(key)
    obs = jnp.zeros((1, obs_dim), jnp.float32)
    acts = jnp.zeros((1, act_dim), jnp.float32)
    critic = _critic(config).init(critic_key, obs, acts)
    return {
        "actor": _actor(config, act_dim).init(actor_key, obs),
        "critic": critic,
        "target_critic": jax.tree.map(jnp.copy, critic),
        "log_temperature": jnp.asarray(math.log(config.init_temperature), jnp.float32),
        "log_alpha_prime": jnp.asarray(INIT_LOG_ALPHA_PRIME, jnp.float32),
    }


def _squash(mean: jax.Array, log_std: jax.Array, noise: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Reparameterised tanh-Gaussian actions ``(B, n, A)`` from standard normal ``noise``
    ``(B, n, A)`` for the per-state ``mean``/``log_std`` ``(B, A)``, and their log-densities
    ``(B, n)``."""
    mean, log_std = mean[:, None], log_std[:, None]
    u = mean + jnp.exp(log_std) * noise
    return jnp.tanh(u), tanh_gaussian_log_prob(mean, log_std, u)


# ---------------------------------------------------------------------------- losses


def cql_penalty(
    q_sampled: jax.Array,
    log_densities: jax.Array,
    q_data: jax.Array,
    temperature: float = 1.0,
    clip_min: float | None = None,
) -> jax.Array:
    """The CQL(H) penalty per state, ``T logsumexp_k((q_k - log q(a_k)) / T) - Q(s, a)``,
    clipped below at ``clip_min`` when given (CORL's ``cql_clip_diff_min``).

    ``q_sampled`` ``(..., K)`` are Q-values at ``K`` sampled actions, ``log_densities``
    (broadcastable to it) the log-densities of the distributions they were drawn from (the
    importance correction), ``q_data`` ``(...)`` the Q-values at the data's actions.
    """
    scaled = (q_sampled - log_densities) / temperature
    penalty = temperature * jax.nn.logsumexp(scaled, axis=-1) - q_data
    return penalty if clip_min is None else jnp.maximum(penalty, clip_min)


def td_target(
    rewards: jax.Array, masks: jax.Array, next_q: jax.Array, discount: float
) -> jax.Array:
    """``r + discount * m * max_k min_j next_q[j, :, k]``.

    ``next_q`` is ``(critics, B, K)``: the target critics at ``K`` actions sampled at ``s'``
    (``K = 1``: the plain backup; ``K > 1``: the max-target backup).
    """
    return rewards + discount * masks * jnp.max(jnp.min(next_q, axis=0), axis=-1)


# ---------------------------------------------------------------------------- training


def _optimizers(config: CQLConfig) -> dict[str, optax.GradientTransformation]:
    return {
        "actor": optax.adam(config.actor_learning_rate),
        "critic": optax.adam(config.critic_learning_rate),
        "log_temperature": optax.adam(config.actor_learning_rate),
        "log_alpha_prime": optax.adam(config.critic_learning_rate),
    }


def _init_opt_states(config: CQLConfig, params: dict[str, Any]) -> dict[str, Any]:
    return {name: tx.init(params[name]) for name, tx in _optimizers(config).items()}


@struct.dataclass
class TrainState:
    """What training updates: parameters (networks and the two log-multipliers), the four
    optimiser states and the key of the actions sampled inside the updates."""

    params: dict[str, Any]
    opt_states: dict[str, Any]
    key: jax.Array


def _alpha_prime(log_alpha_prime: jax.Array) -> jax.Array:
    return jnp.clip(jnp.exp(log_alpha_prime), 0.0, ALPHA_PRIME_MAX)


@functools.lru_cache(maxsize=64)
def _program(config: CQLConfig) -> CQLConfig:
    """``config`` as the compiled update sees it: the fields it does not read as constants
    reset (``steps`` and ``chunk_steps`` are unused inside; ``cql_alpha`` and
    ``target_action_gap`` arrive traced, see :func:`_penalty_settings`), so runs that differ
    only in them (an alpha sweep, the alpha = 0 ablation) share one compiled program, and so
    do their models' inference functions."""
    return dataclasses.replace(config, steps=1, chunk_steps=1, cql_alpha=0.0, target_action_gap=0.0)


def _penalty_settings(config: CQLConfig) -> jax.Array:
    """``[cql_alpha, target_action_gap]``, the traced penalty settings of :func:`_update`."""
    return jnp.asarray([config.cql_alpha, config.target_action_gap], jnp.float32)


def _update(
    state: TrainState,
    batch: dict[str, jax.Array],
    penalty_settings: jax.Array,
    config: CQLConfig,
) -> tuple[TrainState, dict[str, jax.Array]]:
    """One CQL update: all losses from the current parameters, then every optimiser step and
    the Polyak step of the target critics. ``penalty_settings`` is
    ``[cql_alpha, target_action_gap]`` (the values in ``config`` are not read)."""
    params, opt_states = state.params, state.opt_states
    obs, acts, next_obs = batch["observations"], batch["actions"], batch["next_observations"]
    b, act_dim = acts.shape
    n = config.cql_n_actions
    n_backup = config.backup_n_actions if config.backup == "max" else 1
    optimizers = _optimizers(config)
    actor, critic = _actor(config, act_dim), _critic(config)
    temperature = jnp.exp(params["log_temperature"])

    # all the update's random numbers in two draws (each draw is a separately compiled
    # threefry: fewer draws compile much faster); slices: actor loss, pi(s), pi(s'), backup
    key, normal_key, uniform_key = jax.random.split(state.key, 3)
    noise = jax.random.normal(normal_key, (b, 1 + 2 * n + n_backup, act_dim))
    rand_actions = jax.random.uniform(uniform_key, (b, n, act_dim), minval=-1.0, maxval=1.0)
    actor_noise, cur_noise = noise[:, :1], noise[:, 1 : 1 + n]
    next_noise, backup_noise = noise[:, 1 + n : 1 + 2 * n], noise[:, 1 + 2 * n :]

    # the current policy at s and s' (constants for the critics)
    mean, log_std = actor.apply(params["actor"], jnp.concatenate([obs, next_obs]))
    cur_actions, cur_log_probs = _squash(mean[:b], log_std[:b], cur_noise)
    next_actions, next_log_probs = _squash(mean[b:], log_std[b:], next_noise)
    backup_actions, _ = _squash(mean[b:], log_std[b:], backup_noise)

    # TD target from the target critics (no entropy term)
    next_q = critic.apply(
        params["target_critic"],
        jnp.broadcast_to(next_obs[:, None], (b, n_backup, next_obs.shape[-1])),
        backup_actions,
    )
    target = td_target(batch["rewards"], batch["masks"], next_q, config.discount)

    # critics: TD error + penalty over [data, uniform, pi(s), pi(s')] actions in one pass
    actions = jnp.concatenate([acts[:, None], rand_actions, cur_actions, next_actions], axis=1)
    log_densities = jnp.concatenate(
        [jnp.full((b, n), -act_dim * math.log(2.0)), cur_log_probs, next_log_probs], axis=1
    )
    observations = jnp.broadcast_to(obs[:, None], (*actions.shape[:2], obs.shape[-1]))
    cql_alpha = penalty_settings[0]
    if config.lagrange:
        weight = _alpha_prime(params["log_alpha_prime"]) * cql_alpha
        gap = penalty_settings[1]
    else:
        weight, gap = cql_alpha, jnp.zeros((), jnp.float32)

    def critic_loss(critic_params: Any) -> tuple[jax.Array, tuple[jax.Array, ...]]:
        q = critic.apply(critic_params, observations, actions)  # (2, B, 1 + 3n)
        q_data = q[..., 0]
        td = jnp.sum(jnp.mean(jnp.square(q_data - target), axis=-1))
        per_state = cql_penalty(
            q[..., 1:], log_densities, q_data, config.cql_temperature, config.penalty_clip_min
        )
        penalty = jnp.mean(per_state, axis=-1)  # (2,)
        loss = td + weight * jnp.sum(penalty - gap)
        return loss, (td, penalty, jnp.min(q_data, axis=0))

    (c_loss, (td_loss, penalty, q_data)), critic_grads = jax.value_and_grad(
        critic_loss, has_aux=True
    )(params["critic"])

    # actor: alpha log pi - min Q at reparameterised samples, on the current critics
    def actor_loss(actor_params: Any) -> tuple[jax.Array, jax.Array]:
        mean, log_std = actor.apply(actor_params, obs)
        sampled, log_probs = _squash(mean, log_std, actor_noise)
        q = critic.apply(params["critic"], obs, sampled[:, 0])
        return jnp.mean(temperature * log_probs[:, 0] - jnp.min(q, axis=0)), log_probs[:, 0]

    (a_loss, log_probs), actor_grads = jax.value_and_grad(actor_loss, has_aux=True)(params["actor"])

    # temperature: towards the target entropy -|A|
    entropy_gap = jax.lax.stop_gradient(jnp.mean(log_probs) - act_dim)
    temperature_grad = jax.grad(lambda log_t: -log_t * entropy_gap)(params["log_temperature"])

    grads = {
        "actor": actor_grads,
        "critic": critic_grads,
        "log_temperature": temperature_grad,
    }
    if config.lagrange:
        # dual ascent on alpha': maximise alpha' cql_alpha (mean penalty - gap)
        excess = jax.lax.stop_gradient(jnp.mean(penalty) - gap)
        grads["log_alpha_prime"] = jax.grad(
            lambda log_ap: -_alpha_prime(log_ap) * cql_alpha * excess
        )(params["log_alpha_prime"])

    new_params = dict(params)
    new_opt = dict(opt_states)
    for name, grad in grads.items():
        updates, new_opt[name] = optimizers[name].update(grad, opt_states[name], params[name])
        new_params[name] = optax.apply_updates(params[name], updates)
    new_params["target_critic"] = optax.incremental_update(
        new_params["critic"], params["target_critic"], config.tau
    )
    info = {
        "critic_loss": c_loss,
        "td_loss": td_loss,
        "cql_penalty": jnp.mean(penalty),
        "cql_alpha": weight,
        "actor_loss": a_loss,
        "temperature": temperature,
        "entropy": -jnp.mean(log_probs),
        "q_mean": jnp.mean(q_data),
    }
    return TrainState(new_params, new_opt, key), info


def create(config: CQLConfig, key: jax.Array, obs_dim: int, act_dim: int) -> TrainState:
    """Fresh actor, twin critic, target critic (a copy), temperature and alpha'."""
    if not (is_int(obs_dim) and obs_dim > 0 and is_int(act_dim) and act_dim > 0):
        raise SuperbError(f"cql needs positive obs_dim and act_dim, got {obs_dim}, {act_dim}")
    return _fresh_state(key, config=_program(config), obs_dim=int(obs_dim), act_dim=int(act_dim))


@functools.partial(jax.jit, static_argnames=("config", "obs_dim", "act_dim"))
def _fresh_state(key: jax.Array, *, config: CQLConfig, obs_dim: int, act_dim: int) -> TrainState:
    """:func:`create`'s state, as one compiled program (Flax's eager initialisation compiles
    every operation apart, which takes seconds on CPU)."""
    init_key, sample_key = jax.random.split(key)
    params = _init_params(config, init_key, obs_dim, act_dim)
    return TrainState(params, _init_opt_states(config, params), sample_key)


_jitted_update = jax.jit(_update, static_argnames="config")


def update(
    state: TrainState, batch: dict[str, jax.Array], config: CQLConfig
) -> tuple[TrainState, dict[str, jax.Array]]:
    """One jitted CQL update on a batch of normalised transitions ``{observations, actions,
    rewards, next_observations, masks}``: ``(new state, info)`` with the
    :data:`HISTORY_KEYS`."""
    if not isinstance(config, CQLConfig):
        raise SuperbError(f"config must be a CQLConfig, got {type(config).__name__}")
    if config.discount is None:
        raise SuperbError("cql discount is None: resolve it first with with_run_discount")
    return _jitted_update(state, batch, _penalty_settings(config), config=_program(config))


@functools.partial(jax.jit, static_argnames=("config", "length"), donate_argnames=("state",))
def _train_chunk(
    state: TrainState,
    data: dict[str, jax.Array],
    key: jax.Array,
    start: jax.Array,
    penalty_settings: jax.Array,
    *,
    config: CQLConfig,
    length: int,
) -> tuple[TrainState, dict[str, jax.Array]]:
    """``length`` updates from global step ``start`` in one ``lax.scan``; mean diagnostics.
    ``config`` should be ``_program(config)`` and ``penalty_settings`` its
    :func:`_penalty_settings`."""
    n = data["observations"].shape[0]

    def step(state: TrainState, t: jax.Array) -> tuple[TrainState, dict[str, jax.Array]]:
        index = jax.random.randint(jax.random.fold_in(key, t), (config.batch_size,), 0, n)
        batch = {name: array[index] for name, array in data.items()}
        return _update(state, batch, penalty_settings, config)

    return scan_updates(step, state, start + jnp.arange(length, dtype=jnp.int32))


@struct.dataclass
class CQLModel:
    """A trained CQL agent: parameters, observation normalisation and its (static) config.

    ``params`` has the keys ``actor``, ``critic`` (twin), ``target_critic``,
    ``log_temperature`` and ``log_alpha_prime``. ``history[k]`` (``k`` in
    :data:`HISTORY_KEYS`, plus ``step``) holds one entry per chunk of updates: the mean of
    that diagnostic over the chunk, and the number of updates done at its end.
    """

    params: dict[str, Any]
    obs_mean: jax.Array
    obs_std: jax.Array
    history: dict[str, jax.Array]
    config: CQLConfig = struct.field(pytree_node=False)

    @property
    def obs_dim(self) -> int:
        return int(self.obs_mean.shape[0])

    @property
    def act_dim(self) -> int:
        trunk = self.params["actor"]["params"]["trunk"]
        return int(trunk[f"Dense_{len(self.config.actor_hidden)}"]["bias"].shape[0]) // 2


def train_cql(
    observations: np.ndarray,
    actions: np.ndarray,
    rewards: np.ndarray,
    next_observations: np.ndarray,
    masks: np.ndarray,
    config: CQLConfig,
    seed: int,
    *,
    progress: bool = False,
    log: Callable[[int, dict[str, float]], None] | None = None,
    checkpoint: TrainingCheckpoint | None = None,
) -> CQLModel:
    """Train CQL on transitions ``(s, a, r, s', m)``.

    ``observations``/``next_observations`` (N, obs_dim), ``actions`` (N, act_dim) in [-1, 1],
    ``rewards`` (N,) already transformed (sparse goal tasks: :func:`sparse_goal_rewards`),
    ``masks`` (N,) 0 where the step is terminal (no bootstrap) and 1 elsewhere, timeouts
    included. Runs ``config.steps`` updates in chunks of ``config.chunk_steps``; ``progress``
    shows a tqdm bar with the latest chunk's losses, and ``log(updates_done, chunk means of
    HISTORY_KEYS)`` is called after every chunk. With ``checkpoint``, training state is saved as
    it goes and a stopped run continues (:func:`superb.common.resumable.run_chunks`).
    """
    if not isinstance(config, CQLConfig):
        raise SuperbError(f"config must be a CQLConfig, got {type(config).__name__}")
    if not is_int(seed):
        raise SuperbError(f"seed must be an int, got {seed!r}")
    if config.discount is None:
        raise SuperbError(
            "cql discount is None (the run's label discount): resolve it first with "
            "with_run_discount(config, gamma), or set cql.discount"
        )
    obs, acts, rews, next_obs, mask = transition_batch(
        "cql", observations, actions, rewards, next_observations, masks, _ACTION_SLACK
    )
    obs_mean, obs_std = mean_std(obs, config.normalize_observations)
    as32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    data = {
        "observations": as32((obs - obs_mean) / obs_std),
        "actions": as32(np.clip(acts, -1.0, 1.0)),
        "rewards": as32(rews),
        "next_observations": as32((next_obs - obs_mean) / obs_std),
        "masks": as32(mask),
    }
    init_key, sample_key = jax.random.split(jax.random.key(seed))
    state = create(config, init_key, obs.shape[1], acts.shape[1])

    program, penalty_settings = _program(config), _penalty_settings(config)

    def train_chunk(state: TrainState, start: int, length: int) -> tuple[TrainState, Any]:
        return _train_chunk(
            state,
            data,
            sample_key,
            jnp.asarray(start, jnp.int32),
            penalty_settings,
            config=program,
            length=length,
        )

    state, history = run_chunks(
        train_chunk,
        state,
        steps=config.steps,
        chunk_steps=config.chunk_steps,
        history_keys=HISTORY_KEYS,
        desc="cql",
        progress=progress,
        postfix=lambda info: {
            "q": f"{float(info['q_mean']):.3g}",
            "td": f"{float(info['td_loss']):.3g}",
            "penalty": f"{float(info['cql_penalty']):.3g}",
        },
        log_chunk=log,
        checkpoint=checkpoint,
    )
    return CQLModel(
        params=state.params,
        obs_mean=as32(obs_mean),
        obs_std=as32(obs_std),
        history=stacked_history(history),
        config=config,
    )


def train_cql_on(
    data: Trajectories,
    config: CQLConfig,
    seed: int,
    *,
    rewards: np.ndarray | None = None,
    progress: bool = False,
    log: Callable[[int, dict[str, float]], None] | None = None,
    checkpoint: TrainingCheckpoint | None = None,
) -> CQLModel:
    """Train CQL on a :class:`Trajectories` dataset.

    Successors come from ``data.successor_observations()``; masks are ``~data.terminals``
    (timeouts bootstrap). ``rewards`` replaces ``data.rewards`` (e.g.
    ``sparse_goal_rewards(data.rewards)``); they are used as given.
    """
    if not isinstance(data, Trajectories):
        raise SuperbError(f"data must be a Trajectories, got {type(data).__name__}")
    observations, actions, successors, masks = data.transition_arrays()
    return train_cql(
        observations,
        actions,
        data.rewards if rewards is None else rewards,
        successors,
        masks,
        config,
        seed,
        progress=progress,
        log=log,
        checkpoint=checkpoint,
    )


# ---------------------------------------------------------------------------- inference


def _normalize(model: CQLModel, observations: jax.Array) -> jax.Array:
    return (observations - model.obs_mean) / model.obs_std


@jax.jit
def _mean_and_std(model: CQLModel, observations: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The pre-tanh Gaussian's mean and standard deviation."""
    actor = _actor(model.config, model.act_dim)
    mean, log_std = actor.apply(model.params["actor"], _normalize(model, observations))
    return mean, jnp.exp(log_std)


@jax.jit
def _act(model: CQLModel, observations: jax.Array) -> jax.Array:
    mean, _ = _mean_and_std(model, observations)
    return jnp.tanh(mean)


@functools.partial(jax.jit, static_argnames="target")
def _q_value(
    model: CQLModel, observations: jax.Array, actions: jax.Array, target: bool
) -> jax.Array:
    params = model.params["target_critic" if target else "critic"]
    q = _critic(model.config).apply(params, _normalize(model, observations), actions)
    return jnp.min(q, axis=0)


def _observations(model: CQLModel, observations: Any) -> tuple[CQLModel, jax.Array, bool]:
    """Validate a batch ``(B, obs_dim)`` or one state ``(obs_dim,)``: the model as the
    compiled inference sees it (its config through :func:`_program`), the array and whether
    it was one state."""
    if not isinstance(model, CQLModel):
        raise SuperbError(f"model must be a CQLModel, got {type(model).__name__}")
    obs, single = observation_batch(observations, model.obs_dim)
    return model.replace(config=_program(model.config)), jnp.asarray(obs), single


def act(model: CQLModel, observations: Any) -> np.ndarray:
    """Deterministic actions ``tanh(mu(s))`` for states ``(B, obs_dim)``, in (-1, 1).

    One state ``(obs_dim,)`` gives one action ``(act_dim,)``.
    """
    model, obs, single = _observations(model, observations)
    actions = np.asarray(_act(model, obs))
    return actions[0] if single else actions


def sample_actions(model: CQLModel, observations: Any, rng: np.random.Generator) -> np.ndarray:
    """Actions drawn from the tanh-Gaussian policy; ``rng`` gives the noise."""
    model, obs, single = _observations(model, observations)
    mean, std = _mean_and_std(model, obs)
    actions = np.tanh(sample_gaussian(mean, std, rng, None))
    return actions[0] if single else actions


def q_value(
    model: CQLModel, observations: Any, actions: Any, *, target: bool = False
) -> np.ndarray:
    """``min(Q_1, Q_2)(s, a)`` of the online critics (``target=True``: the target critics)."""
    model, obs, single = _observations(model, observations)
    acts = np.asarray(actions, dtype=np.float32).reshape(obs.shape[0], -1)
    if acts.shape[1] != model.act_dim:
        raise SuperbError(f"actions must have {model.act_dim} columns, got {np.shape(actions)}")
    values = np.asarray(_q_value(model, obs, jnp.asarray(acts), target))
    return values[0] if single else values


# ---------------------------------------------------------------------------- checkpoints


def save_cql(
    path: str | os.PathLike[str], model: CQLModel, metadata: dict[str, Any] | None = None
) -> None:
    """Write the model (networks, multipliers, normalisation, history, config) and user
    metadata.

    Optimiser states are not stored: the file is for evaluation, not for resuming training.
    """
    fields = ("params", "obs_mean", "obs_std", "history")
    save_model_file(path, CHECKPOINT_KIND, model, fields, metadata)


def read_cql_metadata(path: str | os.PathLike[str]) -> dict[str, Any]:
    """The user metadata stored by :func:`save_cql`."""
    return read_user_metadata(path, CHECKPOINT_KIND)


def _checkpoint_shapes(config: CQLConfig, obs_dim: int, act_dim: int) -> dict[str, Any]:
    return {
        "params": lambda: _init_params(config, jax.random.key(0), obs_dim, act_dim),
        "obs_mean": (obs_dim,),
        "obs_std": (obs_dim,),
    }


def load_cql(path: str | os.PathLike[str]) -> CQLModel:
    """Read a model written by :func:`save_cql`; the file holds everything needed."""
    state, config, arrays = load_model_file(path, CHECKPOINT_KIND, CQLConfig, _checkpoint_shapes)
    history = load_history(state, HISTORY_KEYS, path)
    return CQLModel(history=history, config=config, **arrays)
