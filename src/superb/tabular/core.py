"""Exact tabular SUPERB: Algorithm 1 on datasets whose states are discrete ids.

The return model V(G|s) is the empirical multiset of the current return labels of every step
that starts in ``s`` (no function approximation), so the algorithm's behaviour can be checked
exactly. A state's proposal is the mean of the top ``top_k`` of its ``num_quantiles``
empirical quantiles at the midpoints ``tau_j = (2j - 1) / (2 Q)``; the empirical quantile at
``tau`` of ``n`` sorted labels is the ``ceil(tau * n)``-th smallest (the inverse CDF). With one
label every quantile is that label; with ``top_k = 1`` and fewer than ``2 Q`` labels the
proposal is the state's largest label.

Each iteration rebuilds V from the current labels, relabels every step with Appendix B.1's
backward induction, ``label_i = r_i + gamma * max(label_{i+1}, proposal(s_{i+1}))``, written
here as a plain loop over each episode (:func:`backward_induction_loop`), independently of the
compiled kernel of :mod:`superb.core`, which the tests compare with it. Episodes end in
terminal states (nothing follows their last step), and only the newest labels are kept.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from superb.data import Trajectories
from superb.errors import DataError, SuperbError

__all__ = [
    "TabularDataset",
    "TabularResult",
    "backward_induction_loop",
    "empirical_top_quantile_mean",
    "monte_carlo_loop",
    "run_tabular_superb",
]


def monte_carlo_loop(rewards: np.ndarray, episode_starts: np.ndarray, gamma: float) -> np.ndarray:
    """Discounted return-to-go of every step, episode by episode (nothing after the end)."""
    return backward_induction_loop(rewards, np.full(len(rewards), -np.inf), episode_starts, gamma)


def backward_induction_loop(
    rewards: np.ndarray, next_proposals: np.ndarray, episode_starts: np.ndarray, gamma: float
) -> np.ndarray:
    """Appendix B.1 for every episode, one step at a time from its end: the last step is
    labelled ``r``; before it ``r_i + gamma * max(label_{i+1}, next_proposals[i])``, where
    ``next_proposals[i]`` is the proposal for the state step ``i`` leads to (-inf: none)."""
    labels = np.zeros(len(rewards), dtype=np.float64)
    for lo, hi in itertools.pairwise(episode_starts):
        following = None
        for i in range(int(hi) - 1, int(lo) - 1, -1):
            if following is None:
                labels[i] = float(rewards[i])
            else:
                labels[i] = float(rewards[i]) + gamma * max(following, float(next_proposals[i]))
            following = labels[i]
    return labels


@dataclass(frozen=True)
class TabularDataset:
    """Rows ``(episode, state, action, reward)`` in episode order, as integer ids.

    ``state_names`` and ``action_names`` map ids back to the user's labels.
    """

    trajectories: Trajectories
    episode_names: tuple[str, ...]
    state_names: tuple[str, ...]
    action_names: tuple[str, ...]

    @property
    def states(self) -> np.ndarray:
        return self.trajectories.observations[:, 0]

    @property
    def actions(self) -> np.ndarray:
        return self.trajectories.actions

    @classmethod
    def from_rows(
        cls,
        episodes: Sequence[object],
        states: Sequence[object],
        actions: Sequence[object],
        rewards: Sequence[float],
    ) -> TabularDataset:
        """Build from parallel columns; an episode's rows must be contiguous and in order."""
        n = len(states)
        if n == 0:
            raise DataError("rows", "the dataset has no rows")
        for name, column in (("episode", episodes), ("action", actions), ("reward", rewards)):
            if len(column) != n:
                raise DataError(name, f"has {len(column)} rows, expected {n} (as 'state')")
        episode_keys = [str(e) for e in episodes]
        starts, seen = [], set()
        for i, key in enumerate(episode_keys):
            if i == 0 or key != episode_keys[i - 1]:
                if key in seen:
                    raise DataError("episode", f"episode '{key}' rows are not contiguous (row {i})")
                seen.add(key)
                starts.append(i)
        state_names, state_ids = _index(states)
        action_names, action_ids = _index(actions)
        trajectories = Trajectories.from_arrays(
            observations=state_ids[:, None],
            actions=action_ids,
            rewards=np.asarray(rewards, dtype=np.float64),
            terminals=np.isin(np.arange(n), np.array([*starts[1:], n]) - 1),
            episode_starts=np.array([*starts, n], dtype=np.int64),
        )
        episode_names = tuple(episode_keys[s] for s in starts)
        return cls(trajectories, episode_names, state_names, action_names)


def _index(values: Sequence[object]) -> tuple[tuple[str, ...], np.ndarray]:
    """Map labels to ids in order of first appearance."""
    names: dict[str, int] = {}
    ids = np.empty(len(values), dtype=np.int64)
    for i, value in enumerate(values):
        ids[i] = names.setdefault(str(value), len(names))
    return tuple(names), ids


def empirical_top_quantile_mean(
    groups: np.ndarray, values: np.ndarray, num_groups: int, num_quantiles: int, top_k: int
) -> np.ndarray:
    """Per group, the mean of the top ``top_k`` of ``num_quantiles`` empirical quantiles.

    Groups with no values get ``-inf`` (no proposal).
    """
    _check_quantiles(num_quantiles, top_k)
    order = np.lexsort((values, groups))
    sorted_values = values[order]
    counts = np.bincount(groups, minlength=num_groups)
    offsets = np.concatenate([[0], np.cumsum(counts)[:-1]])
    taus = (2 * np.arange(num_quantiles - top_k + 1, num_quantiles + 1) - 1) / (2 * num_quantiles)
    present = counts > 0
    ranks = np.ceil(taus[None, :] * counts[present, None]).astype(np.int64)  # 1-based
    ranks = np.clip(ranks, 1, counts[present, None])
    proposal = np.full(num_groups, -np.inf)
    proposal[present] = sorted_values[offsets[present, None] + ranks - 1].mean(axis=1)
    return proposal


def _check_quantiles(num_quantiles: int, top_k: int) -> None:
    if num_quantiles < 1:  # first: otherwise top_k's range reads "1..0"
        raise SuperbError(f"num_quantiles must be >= 1, got {num_quantiles}")
    if not 1 <= top_k <= num_quantiles:
        raise SuperbError(f"top_k must be in 1..{num_quantiles}, got {top_k}")


@dataclass(frozen=True)
class TabularResult:
    """Labels per iteration: ``labels[0]`` Monte-Carlo, ``labels[n]`` after iteration n."""

    labels: tuple[np.ndarray, ...]
    proposals: tuple[np.ndarray, ...]  # proposals[n - 1]: per-state proposal used by iteration n


def run_tabular_superb(
    dataset: TabularDataset,
    iterations: int,
    gamma: float = 1.0,
    *,
    num_quantiles: int = 20,
    top_k: int = 1,
) -> TabularResult:
    """Algorithm 1 with the exact empirical return model."""
    if iterations < 0:
        raise SuperbError(f"iterations must be >= 0, got {iterations}")
    _check_quantiles(num_quantiles, top_k)
    data = dataset.trajectories
    states = dataset.states
    num_states = len(dataset.state_names)
    successor_states = states[np.minimum(np.arange(len(states)) + 1, len(states) - 1)]
    starts = data.episode_starts
    labels = [monte_carlo_loop(data.rewards, starts, gamma)]
    proposals = []
    for _ in range(iterations):
        per_state = empirical_top_quantile_mean(
            states, labels[-1], num_states, num_quantiles, top_k
        )
        # Last steps are terminal: nothing follows them, so they get no proposal.
        next_proposals = np.where(data.is_last, -np.inf, per_state[successor_states])
        labels.append(backward_induction_loop(data.rewards, next_proposals, starts, gamma))
        proposals.append(per_state)
    return TabularResult(tuple(labels), tuple(proposals))
