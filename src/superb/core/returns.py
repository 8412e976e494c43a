"""Return-to-go labels, reward transforms and label clipping.

All computations run over the whole flat dataset at once with one compiled reverse scan
(:func:`backward_induction`), which the SUPERB relabelling in :mod:`superb.core.augment` shares:
a Monte-Carlo return-to-go is the same recursion with no proposals.

End of an episode. A *terminal* last step is followed by nothing: its return is its reward.
A *timeout* last step was cut short: the state after it still has a value, and the return
takes ``timeout_value`` for it, discounted. With AntMaze-style ``r - 1`` rewards an agent that
never reaches the goal earns exactly the floor ``-1 / (1 - gamma)``, the natural
``timeout_value`` for Monte-Carlo labels; a success state that the dataset marks terminal
(OGBench's ``masks``) ends with zero.
"""

from __future__ import annotations

import functools
from typing import Any, Literal

import numba
import numpy as np

from superb.data import Trajectories
from superb.errors import SuperbError

__all__ = [
    "REWARD_TRANSFORMS",
    "average_reward_to_go",
    "backward_induction",
    "clip_labels",
    "floor_value",
    "return_to_go",
    "scale_by_return_range",
    "transform_rewards",
]

RewardTransform = Literal["identity", "antmaze"]
REWARD_TRANSFORMS: tuple[str, ...] = ("identity", "antmaze")


@numba.njit(cache=True, nogil=True)
def _reverse_scan(rewards, next_proposals, is_last, tails, gamma):  # pragma: no cover - numba
    n = rewards.shape[0]
    labels = np.empty(n, dtype=np.float64)
    ret = 0.0
    for i in range(n - 1, -1, -1):
        if is_last[i]:
            ret = rewards[i] + gamma * tails[i]
        else:
            ret = rewards[i] + gamma * max(ret, next_proposals[i])
        labels[i] = ret
    return labels


RELABEL_KERNELS: tuple[str, ...] = ("numba", "associative")


def backward_induction(
    rewards: np.ndarray,
    next_proposals: np.ndarray,
    is_last: np.ndarray,
    tails: np.ndarray,
    gamma: float,
    *,
    kernel: str | None = None,
) -> np.ndarray:
    """The segment-wise reverse scan behind every label in this package.

    For a step ``i`` inside an episode: ``label_i = r_i + gamma * max(label_{i+1}, p_i)``,
    where ``p_i = next_proposals[i]`` is a proposed return for the state step ``i`` leads to.
    For an episode's last step: ``label_i = r_i + gamma * tails[i]``.

    Two kernels compute it. ``numba`` (the default on CPU) is the sequential loop; it equals
    Appendix B.1's ``max(r_i + gamma ret_{i+1}, r_i + gamma p_{i+1})`` bit for bit (``x -> r +
    gamma x`` is monotone, and so is its floating-point rounding). ``associative`` (the default
    on an accelerator) composes the steps' maps ``x -> A + B max(x, C)`` with JAX's parallel
    ``associative_scan`` in float64: on CPU it is 15-20x slower than numba, on a GPU it runs in
    logarithmic depth; it agrees with numba to float64 rounding, not bit for bit (the
    composition regroups the sums). With every proposal ``-inf`` it is the plain discounted
    return-to-go. Returns float64 labels.
    """
    arrays = (
        np.ascontiguousarray(rewards, dtype=np.float64),
        np.ascontiguousarray(next_proposals, dtype=np.float64),
        np.ascontiguousarray(is_last, dtype=np.bool_),
        np.ascontiguousarray(tails, dtype=np.float64),
    )
    kernel = kernel or _default_kernel()
    if kernel == "numba":
        return _reverse_scan(*arrays, float(gamma))
    if kernel == "associative":
        return _associative_reverse_scan(*arrays, float(gamma))
    raise SuperbError(f"unknown relabel kernel '{kernel}' (choose from {RELABEL_KERNELS})")


def _default_kernel() -> str:
    import jax

    return "numba" if jax.default_backend() == "cpu" else "associative"


def _compose(later: tuple, earlier: tuple) -> tuple:
    """Compose two steps' maps ``x -> A + B max(x, C)``: first ``later``, then ``earlier``."""
    import jax.numpy as jnp

    a2, b2, c2 = later
    a1, b1, c1 = earlier
    live = b2 > 0  # b2 = 0: ``later`` ignores its input (an episode's last step)
    safe_b2 = jnp.where(live, b2, 1.0)
    c = jnp.where(live, jnp.maximum(c2, (c1 - a2) / safe_b2), -jnp.inf)
    a = jnp.where(live, a1 + b1 * a2, a1 + b1 * jnp.maximum(a2, c1))
    return a, b1 * b2, c


def _associative_reverse_scan(
    rewards: np.ndarray,
    next_proposals: np.ndarray,
    is_last: np.ndarray,
    tails: np.ndarray,
    gamma: float,
) -> np.ndarray:
    import jax
    import jax.numpy as jnp

    with jax.enable_x64(True):
        # step i: x -> r_i + gamma max(x, p_i) inside an episode, r_i + gamma tail_i at its end
        a = jnp.where(is_last, rewards + gamma * tails, rewards)
        b = jnp.where(is_last, 0.0, gamma)
        c = jnp.where(is_last, -jnp.inf, next_proposals)
        out, _, _ = _jitted_scan()(a, b, c)
        return np.asarray(out, dtype=np.float64)


def _scan_impl(a: Any, b: Any, c: Any) -> Any:
    import jax

    return jax.lax.associative_scan(_compose, (a, b, c), reverse=True)


@functools.cache
def _jitted_scan() -> Any:
    import jax

    return jax.jit(_scan_impl)


def check_gamma(gamma: float) -> float:
    if not 0.0 < gamma <= 1.0:
        raise SuperbError(f"gamma must be in (0, 1], got {gamma}")
    return float(gamma)


def transform_rewards(rewards: np.ndarray, transform: RewardTransform | str) -> np.ndarray:
    """Apply a named reward transform: ``identity`` or ``antmaze`` (``r - 1``, as IQL does)."""
    rewards = np.asarray(rewards, dtype=np.float64)
    if transform == "identity":
        return rewards
    if transform == "antmaze":
        return rewards - 1.0
    raise SuperbError(f"unknown reward transform '{transform}' (choose from {REWARD_TRANSFORMS})")


def floor_value(gamma: float, min_reward: float = -1.0) -> float:
    """The return of earning ``min_reward`` forever: ``min_reward / (1 - gamma)``.

    For ``r - 1`` rewards this is the value of never reaching the goal, the least return any
    state can have. ``-inf`` when ``gamma == 1`` and ``min_reward < 0``.
    """
    gamma = check_gamma(gamma)
    if gamma == 1.0:
        return -np.inf if min_reward < 0 else (np.inf if min_reward > 0 else 0.0)
    return float(min_reward / (1.0 - gamma))


def return_to_go(
    data: Trajectories,
    gamma: float,
    *,
    rewards: np.ndarray | None = None,
    timeout_value: float = 0.0,
) -> np.ndarray:
    """Discounted Monte-Carlo return-to-go of every step of every episode (float64).

    ``rewards`` overrides ``data.rewards`` (for transformed rewards). A timed-out episode
    continues with ``timeout_value`` after its last step (discounted once more); a terminal
    one with zero. ``timeout_value=0`` is the paper's plain sum.
    """
    gamma = check_gamma(gamma)
    if not np.isfinite(timeout_value):
        raise SuperbError(f"timeout_value must be finite, got {timeout_value}")
    rewards = data.rewards if rewards is None else rewards
    if len(rewards) != data.num_steps:
        raise SuperbError(f"rewards have {len(rewards)} steps, the dataset {data.num_steps}")
    tails = np.where(data.timeouts, timeout_value, 0.0)
    no_proposals = np.full(data.num_steps, -np.inf)
    return backward_induction(rewards, no_proposals, data.is_last, tails, gamma)


def average_reward_to_go(data: Trajectories, rewards: np.ndarray | None = None) -> np.ndarray:
    """RvS-R's label (Emmons et al. 2021): the undiscounted reward-to-go of each step divided by
    the steps left in the longest episode, ``sum_{k >= t} r_k / (H - t)``, with ``t`` the step's
    index in its episode and ``H`` the dataset's longest episode (float64)."""
    rewards = data.rewards if rewards is None else np.asarray(rewards, np.float64)
    if len(rewards) != data.num_steps:
        raise SuperbError(f"rewards have {len(rewards)} steps, the dataset {data.num_steps}")
    to_go = return_to_go(data, 1.0, rewards=rewards)
    starts = np.asarray(data.episode_starts)
    lengths = np.diff(starts)
    elapsed = np.arange(data.num_steps) - np.repeat(starts[:-1], lengths)
    return to_go / (int(lengths.max()) - elapsed)


def clip_labels(labels: np.ndarray, low: float = -np.inf, high: float = np.inf) -> np.ndarray:
    """Clip return labels to the feasible range ``[low, high]`` (e.g. ``[-1/(1-gamma), 0]``)."""
    if low > high:
        raise SuperbError(f"clip range is empty: low {low} > high {high}")
    return np.clip(np.asarray(labels, dtype=np.float64), low, high)


def scale_by_return_range(rewards: np.ndarray, trajectory_starts: np.ndarray) -> np.ndarray:
    """IQL's reward normalisation for Gym locomotion: ``rewards * 1000 / (max R - min R)``,
    where ``R`` is the undiscounted return of each trajectory (``trajectory_starts`` are the
    boundaries, ending with the number of steps). All-equal returns leave the rewards as they
    are (there is no range to scale by).
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    starts = np.asarray(trajectory_starts, dtype=np.int64)
    if starts.ndim != 1 or starts.size < 2 or starts[0] != 0 or starts[-1] != rewards.size:
        raise SuperbError("trajectory_starts must run from 0 to the number of steps")
    returns = np.add.reduceat(rewards, starts[:-1])
    spread = float(returns.max() - returns.min())
    return rewards if spread <= 0.0 else rewards * (1000.0 / spread)
