"""Diagnostics that explain a run without rerunning it: true values in mazes, and how well the
return labels are calibrated against them.

**True optimal value of a maze state.** With single-task rewards (``-1`` per step, ``0`` on
reaching the goal, success states terminal), a state ``T`` steps from the goal has value
``-(1 - gamma^T) / (1 - gamma)``. ``T`` comes from the maze geometry: the shortest path from
the state to the goal over free cells (breadth-first over the grid: one cell step is one maze
unit; within the start cell, the straight line to the cell's centre is added) less the goal
tolerance, travelled at the agent's maximum speed. It is a good approximation, not exact: a
real optimal path can cut corners, which makes the true value slightly higher.

**Calibration.** SUPERB's failure mode is overestimation: the max in the backward induction
and the top quantiles of the return model are biased upwards, and the bias compounds over
iterations. :func:`calibration` summarises labels against true values.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = [
    "TaskTruth",
    "calibration",
    "d4rl_antmaze_true_values",
    "grid_distances",
    "maze_true_values",
    "task_true_values",
    "value_of_steps",
]

# A single-task maze's truth: every dataset state's true value, the task's start xy, the true
# value there and a start observation (task_true_values).
TaskTruth = tuple[np.ndarray, np.ndarray, float, np.ndarray]


def grid_distances(maze_map: np.ndarray, goal_ij: tuple[int, int]) -> np.ndarray:
    """Breadth-first distance in cells from ``goal_ij`` over free cells (0); -1 elsewhere."""
    maze_map = np.asarray(maze_map)
    distances = np.full(maze_map.shape, -1, dtype=np.int64)
    if maze_map[goal_ij] != 0:
        raise ValueError(f"goal cell {goal_ij} is a wall")
    distances[goal_ij] = 0
    frontier = [tuple(goal_ij)]
    while frontier:
        next_frontier = []
        for i, j in frontier:
            for di, dj in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                ni, nj = i + di, j + dj
                if (
                    0 <= ni < maze_map.shape[0]
                    and 0 <= nj < maze_map.shape[1]
                    and maze_map[ni, nj] == 0
                    and distances[ni, nj] < 0
                ):
                    distances[ni, nj] = distances[i, j] + 1
                    next_frontier.append((ni, nj))
        frontier = next_frontier
    return distances


def value_of_steps(steps: np.ndarray, gamma: float) -> np.ndarray:
    """``-(1 - gamma^T) / (1 - gamma)``: the return of ``T`` steps of reward -1, then 0."""
    steps = np.asarray(steps, dtype=np.float64)
    if gamma == 1.0:
        return -steps
    return -(1.0 - gamma**steps) / (1.0 - gamma)


def maze_true_values(
    positions_xy: np.ndarray,
    maze_map: np.ndarray,
    goal_xy: np.ndarray,
    *,
    xy_to_ij: Callable[[np.ndarray], tuple[int, int]],
    ij_to_xy: Callable[[tuple[int, int]], np.ndarray],
    maze_unit: float,
    max_speed: float,
    gamma: float,
    goal_tolerance: float,
) -> np.ndarray:
    """The (approximate) optimal value of every position; ``-1/(1-gamma)`` where unreachable."""
    positions_xy = np.asarray(positions_xy, dtype=np.float64)
    goal_xy = np.asarray(goal_xy, dtype=np.float64)
    distances = grid_distances(maze_map, tuple(xy_to_ij(goal_xy)))
    cells = np.array([xy_to_ij(p) for p in positions_xy], dtype=np.int64)
    distinct, which = np.unique(cells, axis=0, return_inverse=True)
    centres = np.array([ij_to_xy(tuple(c)) for c in distinct], dtype=np.float64)[which.ravel()]
    cell_distance = distances[cells[:, 0], cells[:, 1]].astype(np.float64)
    goal_centre = np.asarray(ij_to_xy(tuple(xy_to_ij(goal_xy))), dtype=np.float64)
    # to the own cell's centre, centre to centre along the grid, then to the goal point
    via_grid = (
        np.linalg.norm(positions_xy - centres, axis=1)
        + cell_distance * maze_unit
        + np.linalg.norm(goal_centre - goal_xy)
    )
    length = np.where(cell_distance == 0, np.linalg.norm(positions_xy - goal_xy, axis=1), via_grid)
    steps = np.ceil(np.maximum(length - goal_tolerance, 0.0) / max_speed)
    values = value_of_steps(steps, gamma)
    unreachable = cell_distance < 0
    values[unreachable] = -1.0 / (1.0 - gamma) if gamma < 1 else -np.inf
    return values


def calibration(
    labels: np.ndarray, true_values: np.ndarray, margin: float = 1.0
) -> dict[str, float]:
    """Labels against true values: bias, spread, and how many overestimate by more than
    ``margin`` (in return units), over all states and over the tenth nearest the goal (the
    highest true values), where stitched labels' errors gather (D4RL-procedure
    antmaze-medium-diverse, quick-antmaze-small, seed 0: 0.4 / 1.6 / 3.3 % of all labels after
    1 / 2 / 3 iterations, 2.8 / 6.2 / 7.4 % of the tenth nearest the goal)."""
    truth = np.asarray(true_values, dtype=np.float64)
    error = np.asarray(labels, dtype=np.float64) - truth
    near_goal = truth >= np.quantile(truth, 0.9)
    return {
        "mean_error": float(error.mean()),
        "median_error": float(np.median(error)),
        "rmse": float(np.sqrt(np.mean(error**2))),
        "over_fraction": float(np.mean(error > margin)),
        "over_fraction_near_goal": float(np.mean(error[near_goal] > margin)),
        "under_fraction": float(np.mean(error < -margin)),
        "max_over": float(error.max()),
    }


def task_true_values(data: Any, spec: Any, gamma: float) -> TaskTruth | None:
    """For a single-task OGBench maze: the true value of every dataset state, the task's start
    position, its true value and a start observation (the env's reset observation with its xy
    at the start position: for the point maze the position itself); None for other datasets.
    The maximum speed is the data's largest step. For the point maze that is its top speed
    (0.29 per step on medium stitch, p99 0.28); for the ant it is a rare lurch (0.35, against
    p99 0.26 and p90 0.20 on antmaze-medium-stitch, 1M steps), so the ant's true values are
    optimistic (too few steps to the goal) and the share of labels above them is a lower
    bound of the real overshoot."""
    from superb.envs import make

    if getattr(spec, "env", None) is not None and spec.env.builder == "d4rl_antmaze":
        return d4rl_antmaze_true_values(data, spec.env.kwargs["maze"], gamma)
    if getattr(spec, "task", None) is None or getattr(spec, "env", None) is None:
        return None
    env = make.make_env(spec)
    try:
        first, _ = env.reset(seed=0)
        maze = env.unwrapped
        return _values_with_start(
            data,
            np.asarray(maze.task_infos[maze.cur_task_id - 1]["init_xy"], dtype=np.float64),
            first,
            gamma,
            maze_map=maze.maze_map,
            goal_xy=np.asarray(maze.cur_goal_xy),
            xy_to_ij=lambda p: tuple(maze.xy_to_ij(p)),
            ij_to_xy=lambda ij: np.asarray(maze.ij_to_xy(ij)),
            maze_unit=float(maze._maze_unit),
            goal_tolerance=float(maze._goal_tol),
        )
    finally:
        env.close()


def _values_with_start(
    data: Any, start: np.ndarray, first_observation: np.ndarray, gamma: float, **maze: Any
) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """:func:`maze_true_values` of every dataset state and of ``start``, at the data's largest
    step; the start observation is the env's reset observation with its xy at ``start``."""
    xy = np.asarray(data.observations, dtype=np.float64)[:, :2]
    step_lengths = np.linalg.norm(data.successor_observations()[:, :2] - xy, axis=1)
    values = maze_true_values(
        np.vstack([xy, start[None]]), max_speed=float(step_lengths.max()), gamma=gamma, **maze
    )
    start_observation = np.asarray(first_observation, dtype=np.float64).copy()
    start_observation[:2] = start
    return values[:-1], start, float(values[-1]), start_observation


def d4rl_antmaze_true_values(
    data: Any, maze: str, gamma: float
) -> tuple[np.ndarray, np.ndarray, float, np.ndarray] | None:
    """:func:`task_true_values` for a D4RL AntMaze dataset (D4RL's own file or one made by its
    procedure): the goal is where the data's sparse reward is paid, the centre of the
    rewarded states (the rewards were relabelled at one goal, drawn once with D4RL's noise,
    which the files do not record); the maze is D4RL's evaluation map; the start is the reset
    cell. None when no step is rewarded. The maximum speed is the data's largest step, so,
    as for OGBench's ant, the true values are optimistic and the share of labels above them
    is a lower bound of the overshoot."""
    from superb.data.generators.d4rl_antmaze import GOAL_RADIUS, MAZE_SCALING, cell_xy, maze_walls
    from superb.envs.d4rl_antmaze import D4RL_START_XY, make_d4rl_antmaze_env

    rewarded = np.asarray(data.rewards) > 0
    if not rewarded.any():
        return None
    walls = maze_walls(maze)

    def xy_to_ij(p: np.ndarray) -> tuple[int, int]:
        # the cell whose block holds p: cell (i, j) spans 4 j - 6 <= x < 4 j - 2 (likewise y)
        i = int(np.clip(np.floor((p[1] + 6.0) / MAZE_SCALING), 0, walls.shape[0] - 1))
        j = int(np.clip(np.floor((p[0] + 6.0) / MAZE_SCALING), 0, walls.shape[1] - 1))
        return i, j

    env = make_d4rl_antmaze_env(maze, seed=0)
    try:
        first, _ = env.reset(seed=0)
    finally:
        env.close()
    return _values_with_start(
        data,
        np.asarray(D4RL_START_XY, dtype=np.float64),
        first,
        gamma,
        maze_map=walls,
        goal_xy=np.asarray(data.observations, dtype=np.float64)[rewarded, :2].mean(axis=0),
        xy_to_ij=xy_to_ij,
        ij_to_xy=cell_xy,
        maze_unit=MAZE_SCALING,
        goal_tolerance=GOAL_RADIUS,
    )
