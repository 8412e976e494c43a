"""OGBench's pointmaze data procedure, run locally in OGBench's own ``pointmaze-*-v0`` envs.

Procedure (OGBench ``data_gen_scripts/generate_locomaze.py`` with the flags of its
``commands.sh``). The point agent is steered by the env's BFS oracle: at every step the action is
the unit vector from the agent towards ``get_oracle_subgoal(agent_xy, goal_xy)`` (the centre of
the neighbouring cell that is closest to the goal cell in BFS steps, or of the agent's own cell
when it is in the goal cell) plus N(0, 0.5) noise per coordinate, clipped to [-1, 1].

- ``stitch``: each episode starts in a uniformly drawn free cell; its goal is a uniformly drawn
  cell exactly 4 BFS steps from it (the start cell itself when there is none); 201 stored steps.
- ``navigate``: each episode starts in a uniformly drawn free cell with a goal drawn from the
  "vertex" cells (free cells that are not straight hallway cells); whenever a step succeeds
  (agent within the env's goal tolerance 1.0 of the goal after the step) a new vertex goal is
  drawn; 1001 stored steps (2001 in ``giant``).

The env adds its usual uniform noise (+-1 in x and y) to the start and goal positions; the
generator feeds that noise from its own random generator (see below) instead of the global
``np.random`` the env uses, with the same distribution. ``terminate_at_goal=False``, so every
episode runs to its time limit.

Output layout (exactly the arrays OGBench saves to its ``.npz``; N = episodes x
``max_episode_steps`` stored steps, episode ``e`` at rows ``e*T : (e+1)*T``):

- ``observations`` (N, 2) float32: the observation *before* each step; a pointmaze observation
  is the agent's position (x, y), i.e. ``qpos``.
- ``actions`` (N, 2) float32: the action taken at that step, in [-1, 1].
- ``terminals`` (N,) bool: True on the last stored step of each episode only.
- ``qpos`` (N, 2), ``qvel`` (N, 2) float32: ``info['prev_qpos']`` / ``info['prev_qvel']``, the
  physics state before the step (``qpos`` equals ``observations``).
- ``goal_xy`` (N, 2) float32 (extra, not in OGBench's file): the goal the step's action aimed at.

OGBench's ``load_dataset`` turns this into T-1 transitions per episode: it drops each episode's
last stored step and uses its observation only as the previous step's next observation. Hence
``num_transitions`` counts those transitions and ``ceil(num_transitions / (T - 1))`` whole
episodes are generated (1_000_000 stitch transitions = 5000 episodes of 201 stored steps).

Determinism: all randomness comes from ``np.random.default_rng(seed)``; episode ``e`` uses the
``e``-th child generator (``Generator.spawn``), so a dataset with more episodes extends the one
with fewer, and the result does not depend on ``workers``. The env is reset with a seed drawn
from that child generator. The global ``np.random`` state is neither used nor changed.

Speed: ``get_oracle_subgoal`` runs a full Python BFS on every call. Here the BFS is run once per
goal cell and turned into a table of subgoal cells that reproduces the oracle exactly (same
neighbour order, same strict comparison); the per-step cost is then the env step itself.
"""

from __future__ import annotations

import multiprocessing
from collections import deque
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

from superb.data.generators._checks import require_choice, require_int, require_noise
from superb.data.generators.maze_env import discard_maze_xml, seed_position_noise

__all__ = [
    "ACTION_NOISE",
    "ANT_ACTION_NOISE",
    "BODIES",
    "GOAL_STEPS",
    "KINDS",
    "MAZES",
    "OracleSubgoal",
    "bfs_distances",
    "cells_at_distance",
    "default_max_episode_steps",
    "episodes_needed",
    "generate_locomaze",
    "generate_pointmaze",
    "make_pointmaze_env",
    "maze_cells",
    "subgoal_cells",
]

MAZES = ("medium", "large", "giant")
KINDS = ("stitch", "navigate")
ACTION_NOISE = 0.5  # OGBench commands.sh: --noise=0.5 for every pointmaze dataset
ANT_ACTION_NOISE = 0.2  # and 0.2 for every antmaze dataset
GOAL_STEPS = 4  # stitch: the goal is this many BFS steps from the start cell

# OGBench's neighbour order (up, left, down, right in (i, j)); the oracle's tie-breaking
# depends on it.
_NEIGHBOURS = ((-1, 0), (0, -1), (1, 0), (0, 1))
_KEYS = ("observations", "actions", "terminals", "qpos", "qvel", "goal_xy")

Cell = tuple[int, int]


# ----------------------------------------------------------------------------- grid helpers


def maze_cells(maze_map: np.ndarray) -> tuple[list[Cell], list[Cell]]:
    """All free cells and the "vertex" cells among them, in row-major order (as OGBench).

    A free cell is a vertex unless it is a straight hallway cell: free above and below with walls
    left and right, or free left and right with walls above and below. ``maze_map`` holds 1 for
    walls and 0 for free cells and is surrounded by walls.
    """
    grid = np.asarray(maze_map)
    all_cells: list[Cell] = []
    vertex_cells: list[Cell] = []
    for i in range(grid.shape[0]):
        for j in range(grid.shape[1]):
            if grid[i, j] != 0:
                continue
            all_cells.append((i, j))
            up, down, left, right = grid[i - 1, j], grid[i + 1, j], grid[i, j - 1], grid[i, j + 1]
            vertical_hall = up == 0 and down == 0 and left == 1 and right == 1
            horizontal_hall = left == 0 and right == 0 and up == 1 and down == 1
            if not (vertical_hall or horizontal_hall):
                vertex_cells.append((i, j))
    return all_cells, vertex_cells


def bfs_distances(maze_map: np.ndarray, source_ij: Cell) -> np.ndarray:
    """Shortest-path length in cells (4-neighbour moves) from ``source_ij`` to every cell.

    Returns an int array shaped like ``maze_map``; walls and unreachable cells hold -1. The
    distance is symmetric, so the map from a goal cell gives every cell's distance to that goal.
    """
    grid = np.asarray(maze_map)
    dist = np.full(grid.shape, -1, dtype=np.int64)
    si, sj = int(source_ij[0]), int(source_ij[1])
    if not (0 <= si < grid.shape[0] and 0 <= sj < grid.shape[1]) or grid[si, sj] != 0:
        return dist
    dist[si, sj] = 0
    queue = deque([(si, sj)])
    while queue:
        i, j = queue.popleft()
        for di, dj in _NEIGHBOURS:
            ni, nj = i + di, j + dj
            if (
                0 <= ni < grid.shape[0]
                and 0 <= nj < grid.shape[1]
                and grid[ni, nj] == 0
                and dist[ni, nj] == -1
            ):
                dist[ni, nj] = dist[i, j] + 1
                queue.append((ni, nj))
    return dist


def cells_at_distance(maze_map: np.ndarray, start_ij: Cell, steps: int) -> list[Cell]:
    """Free cells exactly ``steps`` BFS steps from ``start_ij``, in row-major order."""
    dist = bfs_distances(maze_map, start_ij)
    return [(int(i), int(j)) for i, j in np.argwhere(dist == steps)]


def subgoal_cells(maze_map: np.ndarray, goal_ij: Cell) -> np.ndarray:
    """The oracle's subgoal cell for an agent in each cell, given the goal cell.

    Returns an int array (H, W, 2). For every cell (walls included) it applies the rule of
    OGBench's ``get_oracle_subgoal``: start from the agent's own cell and, in the order up, left,
    down, right, move to a free neighbour whose BFS distance to the goal is strictly smaller than
    the current choice's (walls/unreachable count as -1).
    """
    grid = np.asarray(maze_map)
    dist = bfs_distances(grid, goal_ij)
    height, width = grid.shape
    table = np.empty((height, width, 2), dtype=np.int64)
    for i in range(height):
        for j in range(width):
            best = (i, j)
            for di, dj in _NEIGHBOURS:
                ni, nj = i + di, j + dj
                if (
                    0 <= ni < height
                    and 0 <= nj < width
                    and grid[ni, nj] == 0
                    and dist[ni, nj] < dist[best]
                ):
                    best = (ni, nj)
            table[i, j] = best
    return table


class OracleSubgoal:
    """A drop-in for ``env.unwrapped.get_oracle_subgoal(xy, goal_xy)[0]`` with cached BFS.

    ``env`` is an (unwrapped or wrapped) OGBench maze env; its map and its cell geometry
    (``xy_to_ij``/``ij_to_xy``) are read once. One subgoal table per goal cell is kept.
    """

    def __init__(self, env: Any) -> None:
        unwrapped = env.unwrapped
        self.maze_map = np.array(unwrapped.maze_map)
        self._unit = float(unwrapped._maze_unit)
        self._offset_x = float(unwrapped._offset_x)
        self._offset_y = float(unwrapped._offset_y)
        self._fallback = unwrapped.get_oracle_subgoal
        self._tables: dict[Cell, np.ndarray] = {}

    def xy_to_ij(self, xy: Sequence[float]) -> Cell:
        """The env's cell of a position (``int`` truncation, exactly as OGBench's ``xy_to_ij``)."""
        i = int((xy[1] + self._offset_y + 0.5 * self._unit) / self._unit)
        j = int((xy[0] + self._offset_x + 0.5 * self._unit) / self._unit)
        return i, j

    def table(self, goal_ij: Cell) -> np.ndarray:
        """Subgoal xy for an agent in each cell (H, W, 2), for this goal cell."""
        goal_ij = (int(goal_ij[0]), int(goal_ij[1]))
        cached = self._tables.get(goal_ij)
        if cached is None:
            cells = subgoal_cells(self.maze_map, goal_ij)
            cached = np.stack(
                [
                    cells[..., 1] * self._unit - self._offset_x,
                    cells[..., 0] * self._unit - self._offset_y,
                ],
                axis=-1,
            ).astype(np.float64)
            self._tables[goal_ij] = cached
        return cached

    def __call__(self, xy: Sequence[float], goal_xy: Sequence[float]) -> np.ndarray:
        i, j = self.xy_to_ij(xy)
        height, width = self.maze_map.shape
        if not (0 <= i < height and 0 <= j < width):  # off the map: let the env decide
            return np.asarray(self._fallback(np.asarray(xy), np.asarray(goal_xy))[0], float)
        return self.table(self.xy_to_ij(goal_xy))[i, j].copy()


# ----------------------------------------------------------------------------- environment


def default_max_episode_steps(maze: str, kind: str) -> int:
    """Stored steps per episode in OGBench's datasets: stitch 201, navigate 1001 (giant 2001)."""
    require_choice("maze", maze, MAZES)
    require_choice("kind", kind, KINDS)
    if kind == "stitch":
        return 201
    return 2001 if maze == "giant" else 1001


def episodes_needed(num_transitions: int, max_episode_steps: int) -> int:
    """Whole episodes giving at least ``num_transitions`` transitions (T - 1 per episode)."""
    return -(-num_transitions // (max_episode_steps - 1))


def make_pointmaze_env(maze: str, max_episode_steps: int, body: str = "point") -> Any:
    """OGBench's ``{body}maze-{maze}-v0`` as its data script makes it (no termination at goal)."""
    import gymnasium
    import ogbench  # noqa: F401  (registers the maze envs)

    require_choice("maze", maze, MAZES)
    require_choice("body", body, BODIES)
    env = gymnasium.make(
        f"{body}maze-{maze}-v0", terminate_at_goal=False, max_episode_steps=max_episode_steps
    )
    return discard_maze_xml(env)


BODIES = ("point", "ant")


def _point_steer(observation: np.ndarray, direction: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """The point's action: the unit direction to the subgoal plus noise, clipped."""
    return np.clip(direction + noise, -1.0, 1.0)


class _ControllerSteer:
    """A legged body's action: its controller's action for (observation without xy,
    direction), plus noise, clipped (OGBench's collection with a trained low-level policy)."""

    def __init__(self, controller_path: str | None) -> None:
        from superb.data.generators.controller import SHIPPED_ANT_CONTROLLER, Controller

        self.controller = Controller(controller_path or SHIPPED_ANT_CONTROLLER)

    def __call__(
        self, observation: np.ndarray, direction: np.ndarray, noise: np.ndarray
    ) -> np.ndarray:
        inputs = np.concatenate([observation[2:], direction])
        return np.clip(self.controller(inputs) + noise, -1.0, 1.0)


class _Collector:
    """One env plus the cached oracle; generates episodes from given generators."""

    def __init__(
        self,
        maze: str,
        kind: str,
        max_episode_steps: int,
        noise: float,
        body: str = "point",
        controller_path: str | None = None,
    ) -> None:
        self.kind = kind
        self.steps = max_episode_steps
        self.noise = noise
        self.steer = _point_steer if body == "point" else _ControllerSteer(controller_path)
        self.env = make_pointmaze_env(maze, max_episode_steps, body)
        noise_ = seed_position_noise(self.env, 0)
        assert noise_ is not None, "OGBench point mazes have start/goal noise"
        self.position_noise = noise_
        self.oracle = OracleSubgoal(self.env)
        self.all_cells, self.vertex_cells = maze_cells(self.oracle.maze_map)

    def _task(self, rng: np.random.Generator) -> tuple[Cell, Cell]:
        init_ij = self.all_cells[rng.integers(len(self.all_cells))]
        if self.kind == "navigate":
            return init_ij, self.vertex_cells[rng.integers(len(self.vertex_cells))]
        near = cells_at_distance(self.oracle.maze_map, init_ij, GOAL_STEPS)
        return init_ij, (near[rng.integers(len(near))] if near else init_ij)

    def episode(self, rng: np.random.Generator) -> dict[str, np.ndarray]:
        env, unwrapped, steps = self.env, self.env.unwrapped, self.steps
        self.position_noise.rng = rng
        init_ij, goal_ij = self._task(rng)
        env.action_space.seed(int(rng.integers(2**31)))
        ob, _ = env.reset(
            seed=int(rng.integers(2**31)),
            options={"task_info": {"init_ij": init_ij, "goal_ij": goal_ij}},
        )
        action_dim = int(env.action_space.shape[0])
        noise = rng.normal(0.0, self.noise, size=(steps, action_dim))
        widths = {
            "observations": len(ob),
            "actions": action_dim,
            "qpos": len(unwrapped.data.qpos),
            "qvel": len(unwrapped.data.qvel),
            "goal_xy": 2,
        }
        out = {key: np.zeros((steps, width), np.float32) for key, width in widths.items()}
        terminals = np.zeros(steps, dtype=bool)
        goal_xy = np.asarray(unwrapped.cur_goal_xy, dtype=np.float64)
        table = self.oracle.table(self.oracle.xy_to_ij(goal_xy))
        height, width = table.shape[:2]
        for t in range(steps):
            xy = unwrapped.get_xy()
            i, j = self.oracle.xy_to_ij(xy)
            if 0 <= i < height and 0 <= j < width:
                subgoal = table[i, j]
            else:
                subgoal = self.oracle(xy, goal_xy)
            direction = subgoal - xy
            direction = direction / (np.linalg.norm(direction) + 1e-6)
            action = self.steer(ob, direction, noise[t])
            next_ob, _, terminated, truncated, info = env.step(action)
            done = bool(terminated or truncated)
            out["observations"][t] = ob
            out["actions"][t] = action
            out["qpos"][t] = info["prev_qpos"]
            out["qvel"][t] = info["prev_qvel"]
            out["goal_xy"][t] = goal_xy
            terminals[t] = done
            if info["success"] and self.kind == "navigate":
                new_goal = self.vertex_cells[rng.integers(len(self.vertex_cells))]
                unwrapped.set_goal(new_goal)
                goal_xy = np.asarray(unwrapped.cur_goal_xy, dtype=np.float64)
                table = self.oracle.table(self.oracle.xy_to_ij(goal_xy))
            ob = next_ob
            if done:
                break
        if not done or t != steps - 1:  # pragma: no cover - terminate_at_goal=False forbids it
            raise RuntimeError(f"episode ended after {t + 1} of {steps} steps")
        out["terminals"] = terminals
        return out

    def close(self) -> None:
        self.env.close()


# ----------------------------------------------------------------------------- workers

_WORKER: dict[tuple[Any, ...], _Collector] = {}


def _worker_chunk(
    key: tuple[Any, ...], rngs: list[np.random.Generator]
) -> list[dict[str, np.ndarray]]:
    if key not in _WORKER:
        _WORKER[key] = _Collector(*key)
    return [_WORKER[key].episode(rng) for rng in rngs]


def _chunks(items: list[Any], size: int) -> Iterator[list[Any]]:
    for start in range(0, len(items), size):
        yield items[start : start + size]


def _concatenate(episodes: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {key: np.concatenate([ep[key] for ep in episodes]) for key in _KEYS}


# ----------------------------------------------------------------------------- public API


def generate_pointmaze(
    maze: str,
    kind: str,
    num_transitions: int,
    seed: int,
    *,
    progress: bool = True,
    noise: float = ACTION_NOISE,
    max_episode_steps: int | None = None,
    workers: int = 1,
) -> dict[str, np.ndarray]:
    """Generate an OGBench-procedure pointmaze dataset as raw arrays (layout: module docstring).

    Args:
        maze: "medium", "large" or "giant" (the env ``pointmaze-{maze}-v0``).
        kind: "stitch" or "navigate".
        num_transitions: at least this many transitions (T - 1 per episode of T stored steps);
            whole episodes are generated.
        seed: seeds everything (``np.random.default_rng(seed)``).
        progress: show a tqdm bar over episodes.
        noise: std of the Gaussian action noise (OGBench: 0.5).
        max_episode_steps: stored steps per episode T; default OGBench's (stitch 201, navigate
            1001, giant navigate 2001).
        workers: processes stepping env copies in parallel (each with its own env; the output is
            identical for any number of workers).
    """
    return generate_locomaze(
        "point",
        maze,
        kind,
        num_transitions,
        seed,
        progress=progress,
        noise=noise,
        max_episode_steps=max_episode_steps,
        workers=workers,
    )


def generate_locomaze(
    body: str,
    maze: str,
    kind: str,
    num_transitions: int,
    seed: int,
    *,
    progress: bool = True,
    noise: float = ACTION_NOISE,
    max_episode_steps: int | None = None,
    workers: int = 1,
    controller_path: str | None = None,
) -> dict[str, np.ndarray]:
    """:func:`generate_pointmaze` for any OGBench maze body: ``point`` (the action is the
    direction to the oracle's subgoal plus noise) or ``ant`` (the controller's action for that
    direction plus noise; ``controller_path`` defaults to the shipped controller)."""
    body = require_choice("body", body, BODIES)
    maze = require_choice("maze", maze, MAZES)
    kind = require_choice("kind", kind, KINDS)
    num_transitions = require_int("num_transitions", num_transitions, 1)
    seed = require_int("seed", seed, 0)
    noise = require_noise(noise)
    workers = require_int("workers", workers, 1)
    if max_episode_steps is None:
        max_episode_steps = default_max_episode_steps(maze, kind)
    steps = require_int("max_episode_steps", max_episode_steps, 2)
    key = (maze, kind, steps, noise, body, controller_path)

    from superb.common.progress import progress_bar

    num_episodes = episodes_needed(num_transitions, steps)
    rngs = np.random.default_rng(seed).spawn(num_episodes)
    bar = progress_bar(
        total=num_episodes, desc=f"{body}maze-{maze}-{kind}", unit="ep", disable=not progress
    )
    episodes: list[dict[str, np.ndarray]] = []
    try:
        if workers == 1:
            collector = _Collector(*key)
            try:
                for rng in rngs:
                    episodes.append(collector.episode(rng))
                    bar.update(1)
            finally:
                collector.close()
        else:
            chunk = max(1, min(50, num_episodes // (4 * workers)))
            context = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
                futures = [pool.submit(_worker_chunk, key, part) for part in _chunks(rngs, chunk)]
                for future in futures:
                    part = future.result()
                    episodes.extend(part)
                    bar.update(len(part))
    finally:
        bar.close()
    return _concatenate(episodes)
