"""The tabular limit of stitching a maze's recordings, and SUPERB with a tabular stand-in for
its return model: diagnostics of how far a run's labels could reach and how far its
proposal rule lets them, with no network in the way (``experiments/antmaze_tabular_superb.py``,
``experiments/antmaze_policy_on_labels.py``).

The plane is cut into squares; two steps whose states lie in one square count as the same
place, where an agent may switch from one recording to the other.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from superb.tabular.core import empirical_top_quantile_mean

__all__ = [
    "cell_proposals",
    "data_steps_to_goal",
    "stitched_steps_to_goal",
    "tabular_superb_labels",
]


def _squares(
    points_xy: np.ndarray, query_xy: np.ndarray, cell_size: float
) -> tuple[np.ndarray, np.ndarray, int]:
    """Square indices of ``points_xy`` and of ``query_xy`` in one numbering, and its size."""
    if not cell_size > 0:
        raise ValueError(f"cell_size must be > 0, got {cell_size!r}")
    points = np.asarray(points_xy, dtype=np.float64)
    cells = np.floor(np.vstack([points, np.asarray(query_xy, dtype=np.float64)]) / cell_size)
    _, ids = np.unique(cells.astype(np.int64), axis=0, return_inverse=True)
    ids = ids.ravel()
    return ids[: len(points)], ids[len(points) :], int(ids.max()) + 1


def stitched_steps_to_goal(
    positions_xy: np.ndarray,
    successor_xy: np.ndarray,
    at_goal: np.ndarray,
    continues: np.ndarray,
    has_successor: np.ndarray,
    cell_size: float,
    max_switches: int | None = None,
    max_sweeps: int = 100_000,
) -> np.ndarray:
    """The fewest steps from each step to a goal step when an agent may follow any recorded
    step and switch to any other step that starts in the same ``cell_size`` square of the
    plane, at most ``max_switches`` times (None: any number): the tabular limit of stitching
    the data, the labels perfect stitching would give (``value_of_steps`` of the result) with
    none of a return model's errors. ``max_switches=0`` counts along the recording alone (the
    Monte-Carlo labels); SUPERB's n-th iteration can at best reach ``max_switches=n``.

    ``continues[t]``: row ``t + 1`` is step ``t``'s successor in its own recording;
    ``has_successor[t]``: step ``t`` leads to the state at ``successor_xy[t]`` (False at a
    terminal, or at an episode's end with no successor state on record). ``D[t] = 0`` where
    ``at_goal[t]``; otherwise 1 plus the least of ``D[t + 1]`` (when it continues) and, with a
    switch left, ``D[u]`` of the steps ``u`` with one switch fewer whose state lies in the
    cell of ``successor_xy[t]``; ``inf`` where no goal can be reached. Each level is solved by
    sweeps of that relation from ``inf`` to its fixed point. Switching within a cell is free,
    so with cells wider than the agent's step the counts are optimistic."""
    xy = np.asarray(positions_xy, dtype=np.float64)
    successors = np.asarray(successor_xy, dtype=np.float64)
    goal = np.asarray(at_goal, dtype=bool)
    onward = np.asarray(continues, dtype=bool) & ~goal
    onward[-1:] = False
    leads = np.asarray(has_successor, dtype=bool) & ~goal
    if max_switches is not None and max_switches < 0:
        raise ValueError(f"max_switches must be >= 0 or None, got {max_switches!r}")
    n = xy.shape[0]
    own, successor_cell, count = _squares(xy, successors, cell_size)
    order = np.argsort(own, kind="stable")
    starts = np.flatnonzero(np.r_[True, np.diff(own[order]) != 0])
    occupied = own[order][starts]
    following = np.minimum(np.arange(n) + 1, n - 1)

    def best_of_cells(steps: np.ndarray) -> np.ndarray:
        best = np.full(count, np.inf)
        best[occupied] = np.minimum.reduceat(steps[order], starts)
        return best

    def solve(switch_to: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """The fixed point of the relation with ``switch_to(steps)`` the cells' best values
        one switch away."""
        steps = np.where(goal, 0.0, np.inf)
        for _ in range(max_sweeps):
            stay = np.where(onward, steps[following], np.inf)
            switch = np.where(leads, switch_to(steps)[successor_cell], np.inf)
            updated = np.where(goal, 0.0, 1.0 + np.minimum(stay, switch))
            if np.array_equal(updated, steps):
                return steps
            steps = updated
        raise RuntimeError(f"no fixed point after {max_sweeps} sweeps")

    if max_switches is None:  # every sweep may switch again: one fixed point
        return solve(best_of_cells)
    steps = solve(lambda _: np.full(count, np.inf))
    for _ in range(max_switches):
        best = best_of_cells(steps)
        updated = solve(lambda _, best=best: best)
        if np.array_equal(updated, steps):
            break
        steps = updated
    return steps


def data_steps_to_goal(data: Any, cell_size: float, max_switches: int | None = None) -> np.ndarray:
    """:func:`stitched_steps_to_goal` of a maze dataset (a
    :class:`superb.data.trajectories.Trajectories`): positions are the first two observation
    dimensions, goal steps the rewarded ones, and an episode's last step leads on only where
    the file records its next observation and it is not a terminal."""
    continues = ~data.is_last
    recorded = data.next_observations is not None
    return stitched_steps_to_goal(
        np.asarray(data.observations)[:, :2],
        data.successor_observations()[:, :2],
        np.asarray(data.rewards) > 0,
        continues,
        continues | (recorded & ~np.asarray(data.terminals)),
        cell_size,
        max_switches,
    )


def cell_proposals(
    positions_xy: np.ndarray,
    labels: np.ndarray,
    query_xy: np.ndarray,
    cell_size: float,
    top_k: int | None = 5,
    quantiles: int = 20,
    empty: float = -np.inf,
) -> np.ndarray:
    """A tabular stand-in for the return model's proposals: for each query point, the mean of
    the top ``top_k`` of ``quantiles`` empirical quantiles (:func:`empirical_top_quantile_mean`,
    the levels a quantile network estimates) of the labels of the steps in its ``cell_size``
    square; the largest label there with ``top_k=None``; ``empty`` for a square no step lies
    in. With it, SUPERB's backward induction runs with no fitting error, so what remains of a
    run's labels is the proposal rule's own doing."""
    values = np.asarray(labels, dtype=np.float64)
    own, asked, count = _squares(positions_xy, query_xy, cell_size)
    if top_k is None:
        per_square = np.full(count, -np.inf)
        np.maximum.at(per_square, own, values)
    else:
        per_square = empirical_top_quantile_mean(own, values, count, quantiles, top_k)
    return np.where(np.isneginf(per_square), empty, per_square)[asked]


def tabular_superb_labels(
    data: Any, setup: Any, cell_size: float, top_k: int | None, iterations: int
) -> list[np.ndarray]:
    """SUPERB's labels for iterations ``0..iterations`` with :func:`cell_proposals` in place of
    the return model: the run's backward induction, rewards, discount and end rule
    (``setup``, a :class:`superb.core.augment.LabelSetup`), proposals clipped to its range."""
    from superb.core.augment import monte_carlo_labels, relabel

    xy = np.asarray(data.observations)[:, :2]
    successors = data.successor_observations()[:, :2]
    labels = [monte_carlo_labels(data, setup)]
    for _ in range(iterations):
        proposals = cell_proposals(xy, labels[-1], successors, cell_size, top_k, empty=setup.floor)
        proposals = np.clip(proposals, setup.floor, setup.ceiling)
        labels.append(
            relabel(
                data,
                proposals,
                setup.gamma,
                rule=setup.end_rule,
                floor=setup.floor,
                rewards=setup.rewards,
            )
        )
    return labels
