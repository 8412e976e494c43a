"""True maze values on a hand-checkable maze, and calibration statistics on synthetic labels."""

from __future__ import annotations

import numpy as np
import pytest

from superb.envs.diagnostics import (
    calibration,
    cell_proposals,
    grid_distances,
    maze_true_values,
    stitched_steps_to_goal,
    tabular_superb_labels,
    value_of_steps,
)

# 0 = free, 1 = wall. Cells (i, j); a cell's centre is (x, y) = (2 j, 2 i), unit 2.
MAZE = np.array(
    [
        [1, 1, 1, 1, 1],
        [1, 0, 0, 0, 1],
        [1, 1, 1, 0, 1],
        [1, 0, 0, 0, 1],
        [1, 1, 1, 1, 1],
    ]
)


def xy_to_ij(xy: np.ndarray) -> tuple[int, int]:
    return round(float(xy[1]) / 2), round(float(xy[0]) / 2)


def ij_to_xy(ij: tuple[int, int]) -> np.ndarray:
    return np.array([2.0 * ij[1], 2.0 * ij[0]])


def test_grid_distances_by_hand() -> None:
    d = grid_distances(MAZE, (1, 1))
    # the corridor winds (1,1) (1,2) (1,3) (2,3) (3,3) (3,2) (3,1)
    assert d[1, 1] == 0 and d[1, 3] == 2 and d[2, 3] == 3 and d[3, 1] == 6
    assert d[0, 0] == -1 and d[2, 1] == -1  # walls


def test_true_values_by_hand() -> None:
    goal = ij_to_xy((1, 1))
    positions = np.array([ij_to_xy((3, 1)), ij_to_xy((1, 2)), goal + np.array([0.3, 0.0])])
    gamma, speed, tolerance = 0.9, 0.5, 0.5
    values = maze_true_values(
        positions,
        MAZE,
        goal,
        xy_to_ij=xy_to_ij,
        ij_to_xy=ij_to_xy,
        maze_unit=2.0,
        max_speed=speed,
        gamma=gamma,
        goal_tolerance=tolerance,
    )
    # (3,1): 6 cells of 2 units = 12, less the tolerance 0.5: 11.5 / 0.5 = 23 steps
    # (1,2): 2 - 0.5 = 1.5 -> 3 steps; next to the goal within tolerance: 0 steps
    expected = [-(1 - gamma**23) / (1 - gamma), -(1 - gamma**3) / (1 - gamma), 0.0]
    np.testing.assert_allclose(values, expected)


def test_value_of_steps() -> None:
    np.testing.assert_allclose(value_of_steps(np.array([0, 1, 2]), 0.5), [0.0, -1.0, -1.5])
    np.testing.assert_allclose(value_of_steps(np.array([3]), 1.0), [-3.0])


def test_calibration_on_synthetic_labels() -> None:
    rng = np.random.default_rng(0)
    truth = rng.uniform(-100, 0, size=10_000)
    labels = truth + 5.0 + rng.normal(0, 2.0, size=truth.size)  # biased up by 5, noise 2
    stats = calibration(labels, truth, margin=1.0)
    assert stats["mean_error"] == pytest.approx(5.0, abs=0.1)
    assert stats["rmse"] == pytest.approx(np.sqrt(25 + 4), abs=0.1)
    # P(5 + N(0, 2) > 1) = P(Z > -2) = 0.977
    assert stats["over_fraction"] == pytest.approx(0.977, abs=0.01)
    assert stats["under_fraction"] == pytest.approx(0.00135, abs=0.001)  # P(Z < -3)


def _antmaze_steps(xy: list[tuple[float, float]], rewards: list[float], step: float) -> object:
    """29-d ant observations at ``xy``, each step an episode of its own (a timeout) whose
    successor is ``step`` further east: the data's largest step is ``step``."""
    from superb.data.trajectories import Trajectories

    observations = np.zeros((len(xy), 29))
    observations[:, :2] = xy
    successors = observations.copy()
    successors[:, 0] += step
    return Trajectories.from_arrays(
        observations,
        np.zeros((len(xy), 8)),
        np.asarray(rewards, dtype=np.float64),
        timeouts=np.ones(len(xy), dtype=bool),
        next_observations=successors,
    )


def test_d4rl_antmaze_true_values_by_hand() -> None:
    """D4RL's medium evaluation map: from the reset cell (1, 1) a shortest path to the goal
    cell (6, 6) is 10 cells long (as short as the Manhattan distance can be: (1,1) (2,1) (2,2)
    (3,2) (3,3) (3,4) (4,4) (4,5) (4,6) (5,6) (6,6)), from (1, 2) 9; a cell is 4 units; the
    reward is paid at (20.9, 20.5), 1.0296 from the goal cell's centre (20, 20)."""
    from superb.envs.diagnostics import d4rl_antmaze_true_values

    goal = (20.9, 20.5)
    data = _antmaze_steps([(0.0, 0.0), (4.0, 0.0), goal, goal], [0, 0, 1, 1], step=0.25)
    gamma = 0.997
    values, start, start_value, start_observation = d4rl_antmaze_true_values(data, "medium", gamma)
    to_goal = np.hypot(0.9, 0.5)
    # ceil((40 + 1.0296 - 0.5) / 0.25) = 163 steps, ceil((36 + 1.0296 - 0.5) / 0.25) = 147
    assert np.ceil((40 + to_goal - 0.5) / 0.25) == 163
    expected = [-(1 - gamma**163) / (1 - gamma), -(1 - gamma**147) / (1 - gamma), 0.0, 0.0]
    np.testing.assert_allclose(values, expected)
    np.testing.assert_allclose(start, [0.0, 0.0])
    assert start_value == pytest.approx(expected[0])
    assert start_observation.shape == (29,) and np.all(start_observation[:2] == 0.0)
    unrewarded = _antmaze_steps([(0.0, 0.0), (4.0, 0.0)], [0, 0], step=0.25)
    assert d4rl_antmaze_true_values(unrewarded, "medium", gamma) is None


def test_calibration_near_the_goal_is_the_tenth_with_the_highest_true_values() -> None:
    truth = -np.arange(1000.0)  # 0 (at the goal) down to -999
    labels = truth.copy()
    labels[:100] += 5.0  # the 100 states nearest the goal overestimated
    labels[500:550] += 5.0  # and 50 far away
    stats = calibration(labels, truth, margin=1.0)
    assert stats["over_fraction"] == pytest.approx(150 / 1000)
    assert stats["over_fraction_near_goal"] == pytest.approx(1.0)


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
        assert value == pytest.approx(np.quantile(labels[same], levels).mean())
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
    continues = ~np.asarray(timeouts) & ~np.asarray(terminals)
    setup = LabelSetup(rewards, "antmaze", gamma, "bootstrap", floor, 0.0)
    iterations = tabular_superb_labels(data, setup, cell_size=1.0, top_k=None, iterations=3)
    for switches, labels in enumerate(iterations):
        steps = stitched_steps_to_goal(
            xy, successors, at_goal, continues, np.asarray(timeouts) | continues, 1.0, switches
        )
        reached = np.isfinite(steps)
        np.testing.assert_allclose(labels[reached], value_of_steps(steps[reached], gamma))
        assert (labels[~reached] < value_of_steps(steps[reached], gamma).min()).all()
    assert np.isfinite(steps).sum() > 50
