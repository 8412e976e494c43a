"""True maze values on a hand-checkable maze, and calibration statistics on synthetic labels."""

from __future__ import annotations

import numpy as np
import pytest

from superb.envs.diagnostics import (
    calibration,
    grid_distances,
    maze_true_values,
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
