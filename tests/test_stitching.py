"""The tabular stitching limit and SUPERB with square-wise proposals (superb.tabular.stitching),
against hand-worked examples, a naive Bellman-Ford and numpy's quantiles."""

from __future__ import annotations

import numpy as np
import pytest

from superb.envs.diagnostics import value_of_steps
from superb.tabular.stitching import (
    cell_proposals,
    data_steps_to_goal,
    stitched_steps_to_goal,
    tabular_superb_labels,
)


def test_stitched_steps_by_hand() -> None:
    # Recording A walks cells 0 -> 1 -> 2 and stops (no successor for its last step);
    # recording B walks cells 2 -> 3 -> 4, the goal. A reaches the goal only by switching to
    # B in cell 2: from cell 0 that is 2 steps of A and 2 of B.
    xy = np.array([[0.1, 0], [1.1, 0], [2.2, 0], [2.6, 0], [3.5, 0], [4.5, 0]])
    successors = np.array([[1.1, 0], [2.2, 0], [2.2, 0], [3.5, 0], [4.5, 0], [4.5, 0]])
    at_goal = np.array([False, False, False, False, False, True])
    continues = np.array([True, True, False, True, True, False])
    flags = (at_goal, continues, continues)
    along = stitched_steps_to_goal(xy, successors, *flags, cell_size=1.0, max_switches=0)
    np.testing.assert_array_equal(along, [np.inf, np.inf, np.inf, 2, 1, 0])
    for switches in (1, 2, None):
        steps = stitched_steps_to_goal(xy, successors, *flags, cell_size=1.0, max_switches=switches)
        np.testing.assert_array_equal(steps, [4, 3, np.inf, 2, 1, 0])
    # cells of 0.4: A's end (2.2) and B's start (2.6) no longer share one, A cannot switch
    steps = stitched_steps_to_goal(xy, successors, *flags, cell_size=0.4)
    np.testing.assert_array_equal(steps, along)


def naive_stitched_steps(
    cells: list, successor_cells: list, goal: list, continues: list, leads: list, switches: int
) -> list:
    """Bellman-Ford over (step, switches left), one Python loop per relaxation."""
    n = len(cells)
    steps = [[0.0 if goal[t] else np.inf for _ in range(switches + 1)] for t in range(n)]
    changed = True
    while changed:
        changed = False
        for t in range(n):
            for k in range(switches + 1):
                if goal[t]:
                    continue
                options = [steps[t + 1][k]] if continues[t] else []
                if leads[t] and k > 0:
                    options += [steps[u][k - 1] for u in range(n) if cells[u] == successor_cells[t]]
                candidate = 1.0 + min(options, default=np.inf)
                if candidate < steps[t][k]:
                    steps[t][k], changed = candidate, True
    return [row[switches] for row in steps]


@pytest.mark.parametrize("switches", [0, 1, 2, None])
def test_stitched_steps_match_a_naive_reference(switches: int | None) -> None:
    rng = np.random.default_rng(3)
    walks = [
        np.cumsum(rng.normal(0, 0.4, size=(8, 2)), axis=0) + rng.uniform(0, 3, 2) for _ in range(25)
    ]
    xy = np.clip(np.concatenate([w[:-1] for w in walks]), 0, 3)
    successors = np.clip(np.concatenate([w[1:] for w in walks]), 0, 3)
    continues = np.concatenate([np.r_[np.ones(6, bool), False] for _ in walks])
    at_goal = np.linalg.norm(xy - 2.5, axis=1) < 0.4
    has_successor = continues | (rng.random(len(xy)) < 0.5)
    steps = stitched_steps_to_goal(
        xy, successors, at_goal, continues, has_successor, cell_size=1.0, max_switches=switches
    )
    cells = [tuple(c) for c in np.floor(xy).astype(int)]
    successor_cells = [tuple(c) for c in np.floor(successors).astype(int)]
    expected = naive_stitched_steps(
        cells,
        successor_cells,
        list(at_goal),
        list(continues),
        list(has_successor),
        30 if switches is None else switches,  # no path here needs more
    )
    np.testing.assert_array_equal(steps, expected)
    # more switches reach more steps (6 / 14 / 83 / 162 of 175 here): cases worth checking
    assert np.isfinite(steps).sum() >= {0: 5, 1: 10, 2: 50, None: 150}[switches]


def test_cell_proposals_match_numpy_quantiles_per_cell() -> None:
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 3, size=(400, 2))
    labels = rng.normal(size=400)
    queries = np.array([[0.5, 0.5], [2.5, 1.5], [7.0, 7.0]])
    got = cell_proposals(xy, labels, queries, cell_size=1.0, top_k=5)
    levels = (2 * np.arange(15, 20) + 1) / 40
    for query, value in zip(queries[:2], got[:2], strict=True):
        same = (np.floor(xy) == np.floor(query)).all(axis=1)
        assert value == pytest.approx(
            np.quantile(labels[same], levels, method="inverted_cdf").mean()
        )
    assert got[2] == -np.inf  # no step in that square
    largest = cell_proposals(xy, labels, queries[:1], cell_size=1.0, top_k=None)
    assert largest[0] == labels[(np.floor(xy) == 0).all(axis=1)].max()


def test_largest_cell_proposals_give_the_stitching_limit() -> None:
    # SUPERB's backward induction with each square's largest label as the proposal is
    # exactly the tabular stitching limit with one more switch per iteration
    from superb.core.augment import LabelSetup
    from superb.data.trajectories import Trajectories

    rng = np.random.default_rng(3)
    walks = [
        np.cumsum(rng.normal(0, 0.4, size=(8, 2)), axis=0) + rng.uniform(0, 3, 2) for _ in range(25)
    ]
    xy = np.clip(np.concatenate([w[:-1] for w in walks]), 0, 3)
    successors = np.clip(np.concatenate([w[1:] for w in walks]), 0, 3)
    at_goal = np.linalg.norm(xy - 2.5, axis=1) < 0.4
    # every recording ends at its first goal step (terminal) or times out after 7 steps
    keep, starts, terminals, timeouts = [], [], [], []
    for i in range(25):
        rows = np.arange(7 * i, 7 * i + 7)
        hit = np.flatnonzero(at_goal[rows])
        rows = rows[: hit[0] + 1] if hit.size else rows
        starts.append(len(keep))
        keep += list(rows)
        terminals += [False] * (len(rows) - 1) + [bool(hit.size)]
        timeouts += [False] * (len(rows) - 1) + [not hit.size]
    keep = np.array(keep)
    xy, successors, at_goal = xy[keep], successors[keep], at_goal[keep]
    observations = np.concatenate([xy, np.zeros((len(xy), 1))], axis=1)
    data = Trajectories.from_arrays(
        observations,
        np.zeros((len(xy), 1)),
        at_goal.astype(float),
        terminals=np.array(terminals),
        timeouts=np.array(timeouts),
        next_observations=np.concatenate([successors, np.zeros((len(xy), 1))], axis=1),
    )
    gamma, floor = 0.9, -10.0
    rewards = at_goal - 1.0
    setup = LabelSetup(rewards, "antmaze", gamma, "bootstrap", floor, 0.0)
    iterations = tabular_superb_labels(data, setup, cell_size=1.0, top_k=None, iterations=3)
    for switches, labels in enumerate(iterations):
        steps = data_steps_to_goal(data, cell_size=1.0, max_switches=switches)
        reached = np.isfinite(steps)
        np.testing.assert_allclose(labels[reached], value_of_steps(steps[reached], gamma))
        assert (labels[~reached] < value_of_steps(steps[reached], gamma).min()).all()
    assert np.isfinite(steps).sum() > 50
