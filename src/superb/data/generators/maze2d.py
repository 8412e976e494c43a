"""D4RL's maze2d data procedure, run in Gymnasium-Robotics' PointMaze (``PointMaze_*-v3``).

Procedure (D4RL ``scripts/generation/generate_maze2d_datasets.py`` with
``d4rl/pointmaze/waypoint_controller.py``), in one continuous stream without env resets:

1. A navigation target is drawn uniformly over the free cells, plus U(-0.1, 0.1) in x and y
   (D4RL's ``MazeEnv.set_target``).
2. On a new target cell the planner finds the greedy path of D4RL's 50-iteration, γ = 0.99
   tabular Q-iteration on the grid (reward 1 in the target cell). With deterministic moves its
   greedy action is the move to the neighbour with the smallest BFS distance to the target, ties
   broken by D4RL's action order (stay, j-1, j+1, i-1, i+1), which is what is computed here (a
   test checks it against an independent Q-iteration). Every waypoint is its cell's centre
   minus U(0, 0.2) in each of (i, j); the last is the exact centre of the target cell.
3. PD control towards the current waypoint: ``a = clip(10 (wp - pos) - 1 * vel, -1, 1)``; the
   waypoint advances when the agent is within 0.1 of it and moved less than 0.1 in the last
   step. The target is "reached" when the agent is within 0.1 of the target cell's centre (and
   moved less than 0.1); then D4RL aims at the cell centre itself.
4. Gaussian noise ``N(0, noise)`` is added to the action, which is clipped to [-1, 1] (D4RL's
   ``--noisy`` flag uses 0.5; Minari's re-creation of these datasets uses 0.5 too).
5. When the target is reached, or after ``max_episode_steps`` (300 / 600 / 800) further steps
   without reaching it, a new target is drawn; the stream goes on from the same state.

Env: ``gymnasium.make("PointMaze_{UMaze,Medium,Large}-v3", continuing_task=True,
reset_target=False)``: the generator, not the env, moves the target (the env's own
``reset_target`` would switch at 0.45 without the controller's stop). The stream starts from the
env's own ``reset`` state. The maps equal D4RL's; Gymnasium-Robotics' coordinates are
``x = j + 0.5 - W/2``, ``y = H/2 - i - 0.5`` (D4RL used (i, j) directly).

Output layout (D4RL's HDF5 keys; N = ``num_transitions`` steps):

- ``observations`` (N, 4) float32: (x, y, vx, vy) before the step.
- ``actions`` (N, 2) float32.
- ``rewards`` (N,) float32: the env's reward rule against the *fixed evaluation goal* (the
  centre of D4RL's ``G`` cell, see :func:`maze2d_goal_xy`), on the state *after* the step:
  sparse = 1 if the distance is <= 0.45 (Gymnasium-Robotics' goal radius), dense = exp(-distance).
  (D4RL's relabel script used radius 0.5 on the state *before* the step, an off-by-one the
  released v1 files carry; ``infos/qpos`` allows recomputing it.)
- ``terminals`` (N,) bool: all False (the stream never terminates).
- ``timeouts`` (N,) bool: True where a target was reached or given up (D4RL's ``done``; D4RL's
  files call these ``timeouts``), and on the last step of the dataset.
- ``infos/goal`` (N, 2) float32: the navigation target the step aimed at.
- ``infos/qpos`` (N, 2), ``infos/qvel`` (N, 2) float32: physics state before the step.

Departure from D4RL's script: after a ``done`` step D4RL's loop keeps the *old* observation
(``s`` is not updated), so its next row repeats a stale state; here the stream stays continuous.

Determinism: all randomness from ``np.random.default_rng(seed)`` (env reset seeded from it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from superb.data.generators._checks import require_choice, require_int, require_noise
from superb.data.generators.maze_env import discard_maze_xml
from superb.data.generators.pointmaze import bfs_distances

__all__ = [
    "ENV_IDS",
    "GOAL_CELLS",
    "MAX_EPISODE_STEPS",
    "MAZES",
    "REWARDS",
    "WaypointController",
    "generate_maze2d",
    "make_maze2d_env",
    "maze2d_goal_xy",
    "maze2d_map",
    "plan_cells",
    "wall_grid",
]

MAZES = ("umaze", "medium", "large")
REWARDS = ("sparse", "dense")
ENV_IDS = {
    "umaze": "PointMaze_UMaze-v3",
    "medium": "PointMaze_Medium-v3",
    "large": "PointMaze_Large-v3",
}
MAX_EPISODE_STEPS = {"umaze": 300, "medium": 600, "large": 800}  # maze2d-*-v1
GOAL_CELLS = {"umaze": (1, 1), "medium": (6, 6), "large": (7, 9)}  # D4RL's 'G' cells (i, j)
ACTION_NOISE = 0.5

SOLVE_THRESHOLD = 0.1
VELOCITY_THRESHOLD = 0.1
P_GAIN = 10.0
D_GAIN = -1.0
WAYPOINT_NOISE = 0.2
TARGET_NOISE = 0.1
_MAX_PLAN_STEPS = 100
# D4RL's gridcraft action order after "stay": (0, -1), (0, +1), (-1, 0), (+1, 0) in (i, j).
_MOVES = ((0, -1), (0, 1), (-1, 0), (1, 0))

Cell = tuple[int, int]


def wall_grid(maze_map: Sequence[Sequence[Any]]) -> np.ndarray:
    """A Gymnasium-Robotics maze map as a 0/1 int array (1 = wall; "r"/"g"/"c" cells are free)."""
    return np.array([[1 if cell == 1 else 0 for cell in row] for row in maze_map], dtype=np.int64)


def plan_cells(maze_map: np.ndarray, start_ij: Cell, target_ij: Cell) -> list[Cell]:
    """D4RL's waypoint cells from ``start_ij`` to ``target_ij`` (start excluded, target last).

    The greedy rollout of D4RL's Q-iteration policy: from each cell take the first move, in
    D4RL's order, to the neighbour with the smallest BFS distance to the target; stay when no
    neighbour is closer. At most 100 cells, as D4RL.
    """
    grid = np.asarray(maze_map)
    dist = bfs_distances(grid, target_ij)
    target = (int(target_ij[0]), int(target_ij[1]))
    cell = (int(start_ij[0]), int(start_ij[1]))
    cells: list[Cell] = []
    for _ in range(_MAX_PLAN_STEPS):
        best, best_dist = cell, dist[cell] if dist[cell] >= 0 else math.inf
        for di, dj in _MOVES:
            ni, nj = cell[0] + di, cell[1] + dj
            if not (0 <= ni < grid.shape[0] and 0 <= nj < grid.shape[1]) or grid[ni, nj] != 0:
                continue
            if 0 <= dist[ni, nj] < best_dist:
                best, best_dist = (ni, nj), dist[ni, nj]
        cell = best
        cells.append(cell)
        if cell == target:
            break
    return cells


class WaypointController:
    """D4RL's ``WaypointController`` on a Gymnasium-Robotics maze (positions in env x, y).

    ``maze`` is the env's ``Maze`` object (``env.unwrapped.maze``); ``rng`` draws the waypoint
    offsets.
    """

    def __init__(self, maze: Any, rng: np.random.Generator) -> None:
        self.maze = maze
        self.grid = wall_grid(maze.maze_map)
        self.rng = rng
        self.target_cell: Cell | None = None
        self.target_xy = np.zeros(2)
        self.waypoints: list[np.ndarray] = []
        self.index = 0
        self.prev_location = np.zeros(2)

    def cell_of(self, xy: np.ndarray) -> Cell:
        i, j = self.maze.cell_xy_to_rowcol(xy)
        return int(i), int(j)

    def centre(self, rowcol: Sequence[float]) -> np.ndarray:
        return np.asarray(self.maze.cell_rowcol_to_xy(np.asarray(rowcol, dtype=np.float64)))

    def _new_target(self, location: np.ndarray, target_cell: Cell) -> None:
        start_cell = self.cell_of(location)
        waypoints = []
        for cell in plan_cells(self.grid, start_cell, target_cell):
            rowcol = np.asarray(cell, dtype=np.float64)
            if cell != target_cell:
                rowcol = rowcol - self.rng.uniform(size=2) * WAYPOINT_NOISE
            waypoints.append(self.centre(rowcol))
        self.waypoints = waypoints
        self.index = 0
        self.prev_location = self.centre(start_cell)  # D4RL: the gridified start
        self.target_cell = target_cell
        self.target_xy = self.centre(target_cell)

    def action(
        self, location: np.ndarray, velocity: np.ndarray, target: np.ndarray
    ) -> tuple[np.ndarray, bool]:
        """The PD action towards the current waypoint and whether the target is reached."""
        target_cell = self.cell_of(target)
        if target_cell != self.target_cell:
            self._new_target(location, target_cell)
        dist = np.linalg.norm(location - self.target_xy)
        moved = np.linalg.norm(self.prev_location - location)
        solved = dist < SOLVE_THRESHOLD and moved < VELOCITY_THRESHOLD
        waypoint = self.target_xy if solved else self.waypoints[self.index]
        action = P_GAIN * (waypoint - location) + D_GAIN * velocity
        if (
            not solved
            and np.linalg.norm(location - waypoint) < SOLVE_THRESHOLD
            and moved < VELOCITY_THRESHOLD
        ):
            self.index = min(self.index + 1, len(self.waypoints) - 1)
        self.prev_location = np.array(location, dtype=np.float64)
        return np.clip(action, -1.0, 1.0), bool(solved)


def maze2d_map(maze: str) -> np.ndarray:
    """The 0/1 wall grid of ``maze`` (Gymnasium-Robotics' maps, equal to D4RL's)."""
    from gymnasium_robotics.envs.maze import maps

    maze = require_choice("maze", maze, MAZES)
    layouts = {"umaze": maps.U_MAZE, "medium": maps.MEDIUM_MAZE, "large": maps.LARGE_MAZE}
    return wall_grid(layouts[maze])


def maze2d_goal_xy(maze: str) -> np.ndarray:
    """The fixed evaluation goal of ``maze2d-{maze}-v1`` (centre of D4RL's G cell) in env x, y."""
    height, width = maze2d_map(maze).shape
    i, j = GOAL_CELLS[maze]
    return np.array([j + 0.5 - width / 2, height / 2 - i - 0.5])


def make_maze2d_env(maze: str, reward: str = "sparse", max_episode_steps: int | None = None) -> Any:
    """Gymnasium-Robotics' PointMaze for ``maze`` with a generator-controlled target."""
    import gymnasium
    import gymnasium_robotics

    gymnasium.register_envs(gymnasium_robotics)
    maze = require_choice("maze", maze, MAZES)
    reward = require_choice("reward", reward, REWARDS)
    env = gymnasium.make(
        ENV_IDS[maze],
        continuing_task=True,
        reset_target=False,
        reward_type=reward,
        max_episode_steps=max_episode_steps or MAX_EPISODE_STEPS[maze],
    )
    return discard_maze_xml(env)


def _random_target(
    cells: list[Cell], controller: WaypointController, rng: np.random.Generator
) -> np.ndarray:
    cell = cells[rng.integers(len(cells))]
    return controller.centre(cell) + rng.uniform(-TARGET_NOISE, TARGET_NOISE, size=2)


def set_env_goal(env: Any, target: np.ndarray) -> None:
    unwrapped = env.unwrapped
    unwrapped.goal = np.array(target, dtype=np.float64)
    unwrapped.update_target_site_pos()


def generate_maze2d(
    maze: str,
    num_transitions: int,
    seed: int,
    *,
    reward: str = "sparse",
    noise: float = ACTION_NOISE,
    progress: bool = True,
    max_episode_steps: int | None = None,
) -> dict[str, np.ndarray]:
    """Generate a D4RL-procedure maze2d dataset as raw arrays (layout: module docstring).

    Args:
        maze: "umaze", "medium" or "large".
        num_transitions: number of steps in the stream (exact).
        seed: seeds everything (``np.random.default_rng(seed)``).
        reward: "sparse" or "dense", against the fixed evaluation goal.
        noise: std of the Gaussian action noise (0 reproduces D4RL's script without ``--noisy``).
        progress: show a tqdm bar over steps.
        max_episode_steps: steps after which an unreached target is replaced (default D4RL v1's
            300 / 600 / 800).
    """
    maze = require_choice("maze", maze, MAZES)
    reward = require_choice("reward", reward, REWARDS)
    n = require_int("num_transitions", num_transitions, 1)
    seed = require_int("seed", seed, 0)
    noise = require_noise(noise)
    limit = require_int(
        "max_episode_steps",
        MAX_EPISODE_STEPS[maze] if max_episode_steps is None else max_episode_steps,
        1,
    )

    from superb.common.progress import progress_bar

    rng = np.random.default_rng(seed)
    env = make_maze2d_env(maze, reward, max_episode_steps=n + 1)
    unwrapped = env.unwrapped
    controller = WaypointController(unwrapped.maze, rng)
    cells = [(int(i), int(j)) for i, j in np.argwhere(controller.grid == 0)]
    eval_goal = maze2d_goal_xy(maze)

    out = {
        "observations": np.zeros((n, 4), np.float32),
        "actions": np.zeros((n, 2), np.float32),
        "rewards": np.zeros(n, np.float32),
        "terminals": np.zeros(n, bool),
        "timeouts": np.zeros(n, bool),
        "infos/goal": np.zeros((n, 2), np.float32),
        "infos/qpos": np.zeros((n, 2), np.float32),
        "infos/qvel": np.zeros((n, 2), np.float32),
    }
    env.action_space.seed(int(rng.integers(2**31)))
    obs, _ = env.reset(seed=int(rng.integers(2**31)))
    target = _random_target(cells, controller, rng)
    set_env_goal(env, target)
    noises = rng.normal(0.0, noise, size=(n, 2))
    since_target = 0
    bar = progress_bar(total=n, desc=f"maze2d-{maze}", unit="step", disable=not progress)
    try:
        for t in range(n):
            state = obs["observation"]
            action, done = controller.action(state[:2], state[2:], target)
            action = np.clip(action + noises[t], -1.0, 1.0)
            if since_target >= limit:
                done = True
            out["observations"][t] = state
            out["actions"][t] = action
            out["timeouts"][t] = done
            out["infos/goal"][t] = target
            out["infos/qpos"][t] = unwrapped.data.qpos
            out["infos/qvel"][t] = unwrapped.data.qvel
            obs, _, _, _, _ = env.step(action)
            out["rewards"][t] = unwrapped.compute_reward(obs["achieved_goal"], eval_goal, {})
            since_target += 1
            if done:
                target = _random_target(cells, controller, rng)
                set_env_goal(env, target)
                since_target = 0
            if (t + 1) % 1000 == 0:
                bar.update(1000)
        bar.update(n - bar.n)
    finally:
        bar.close()
        env.close()
    out["timeouts"][-1] = True
    return out
