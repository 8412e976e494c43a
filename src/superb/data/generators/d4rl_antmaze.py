"""D4RL's AntMaze: its maze layouts, its ant in them, and its data procedure run here.

**Layouts and physics.** OGBench's ant (``ogbench/locomaze/assets/ant.xml``) is D4RL's (the
same bodies, joints, 0.02 s steps, frame skip 5; D4RL's gear 1 behind a ±30 normalised box =
OGBench's gear 30 with ctrl ±1), and OGBench places cell (i, j) at (4 j - 4, 4 i - 4) as D4RL
does for a reset cell at (1, 1). So an OGBench ant-maze env built from a D4RL map
(:func:`make_ant_physics`) is D4RL's AntMaze without mujoco-py. The maps (``D4RL_MAZES``) are
D4RL's evaluation maps (``*_MAZE_TEST``); its data maps have the same walls and differ only in
where their ``g`` cells are (``DATA_GOAL_CELLS``).

**The procedure** (D4RL ``scripts/generation/generate_ant_maze_datasets.py`` with
``--noisy``, and ``d4rl/locomotion/maze_env.py``), as :func:`generate_d4rl_antmaze` runs it:

* a goal per episode (``set_target_goal`` after every reset; never re-drawn on arrival, so the
  ant loiters at its goal until the episode ends): a cell from the task's goal cells, at
  xy (4 j - 4, 4 i - 4) + U(0, 1) + U(0, 0.5) per coordinate, then ``max(., 0)``;
* the start: the reset cell (0, 0) with the ant's qpos noise U(-0.1, 0.1) and qvel noise
  0.1 N(0, 1); with multi-start (``non_zero_reset``) the xy is a uniformly drawn free cell that
  is not a ``g`` cell of the data map, + U(0, 1) per coordinate, then ``max(., 0)``;
* every step: D4RL's cell of the ant (``_xy_to_rowcol``: row ``int(1 + y / 4)``, column
  ``int(1 + x / 4)``, xy floored at 1e-4), the next cell on a shortest path to the goal's cell
  (``_get_best_next_rowcol``'s BFS with its neighbour order, :func:`next_cell`), a waypoint in
  it (its xy + U(0, 1) per coordinate, drawn anew every step; the goal itself in the goal's
  cell), and the controller's action for the direction to the waypoint, **sampled** from its
  tanh-Gaussian (``policy.get_action``), plus N(0, 0.2) noise, clipped to [-1, 1];
* 1000-step episodes (``--max_episode_steps``), each ending in a timeout, until
  ``num_transitions`` rows;
* rewards relabelled afterwards at the evaluation goal (``relabel_antmaze_rewards.py``): the
  goal of D4RL's evaluation env, drawn once (its g cell + the same noise), reward = terminal =
  1 when the xy after the step is within 0.5 of it.

The tasks (the flags in D4RL's file names ``..._multistart_{S}_multigoal_{G}``):

=================  =======  ============  =============================================
task               maze     multi-start   goals
=================  =======  ============  =============================================
``umaze``          umaze    no            the data map's g cell (the evaluation goal)
``umaze-diverse``  umaze    yes           any free cell
``medium-play``    medium   yes           the data map's g cells ("hand-picked")
``medium-diverse`` medium   yes           any free cell
``large-play``     large    yes           the data map's g cells
``large-diverse``  large    yes           any free cell
=================  =======  ============  =============================================

Choices where D4RL's public script is silent or differs from its files: "diverse" goals
(``multigoal=True``; the script takes the flag and ignores it) are drawn by ``goal_sampler``
from a map without g cells, which is any free cell (reset cell included), so starts may be any
free cell too; the ant's own controller is this project's SAC controller
(:mod:`superb.data.generators.controller`; D4RL's was an rlkit SAC goal-reacher fed the waypoint
vector scaled to norm 10, ours is fed the unit vector, as OGBench's); the script's step counter
makes 1001-step episodes, here they are 1000 (D4RL's ``max_episode_steps``); and the relabelled
reward of an episode's last step uses the state after that step, not the next episode's first
row as the relabelling script does.

Output: D4RL's AntMaze v2 layout (``observations`` 29 = qpos[:15] + qvel[:14], ``actions``,
``rewards``, ``terminals``, ``timeouts``, ``infos/goal``, ``infos/qpos``, ``infos/qvel``; no
``next_observations``), so it is read and evaluated exactly as a user's D4RL file.

Determinism: all randomness comes from ``np.random.default_rng(seed)``: the evaluation goal
from its first child generator, episode ``e`` from child ``e + 1`` (``Generator.spawn``), so a
larger dataset extends a smaller one.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np

from superb.data.generators._checks import require_choice, require_int, require_noise
from superb.data.generators.maze_env import discard_maze_xml
from superb.errors import SuperbError

__all__ = [
    "ACTION_NOISE",
    "D4RL_MAZES",
    "DATA_GOAL_CELLS",
    "EPISODE_STEPS",
    "EVAL_GOAL_CELLS",
    "MAZE_SCALING",
    "TASKS",
    "cell_xy",
    "d4rl_cell",
    "d4rl_goal_noise",
    "find_mark",
    "generate_d4rl_antmaze",
    "make_ant_physics",
    "maze_walls",
    "next_cell",
]

# D4RL's evaluation layouts (d4rl/locomotion/maze_env.py: U_MAZE_TEST, BIG_MAZE_TEST,
# HARDEST_MAZE_TEST), row i from the top, column j from the left, as D4RL writes them: 1 a
# wall block, 0 free, r the reset cell (RESET), g the evaluation goal cell (GOAL).
D4RL_MAZES: dict[str, tuple[str, ...]] = {
    "umaze": (
        "11111",
        "1r001",
        "11101",
        "1g001",
        "11111",
    ),
    "medium": (
        "11111111",
        "1r011001",
        "10010001",
        "11000111",
        "10010001",
        "10100101",
        "100010g1",
        "11111111",
    ),
    "large": (
        "111111111111",
        "1r0001000001",
        "101101010101",
        "100000010001",
        "101111011101",
        "100101000001",
        "110101010111",
        "100100010g01",
        "111111111111",
    ),
}
# The g cells of D4RL's data maps (U_MAZE, BIG_MAZE, HARDEST_MAZE): the "play" goals.
DATA_GOAL_CELLS: dict[str, tuple[tuple[int, int], ...]] = {
    "umaze": ((3, 1),),
    "medium": ((2, 6), (5, 1), (6, 5)),
    "large": ((1, 6), (3, 5), (3, 10), (5, 2), (7, 4), (7, 6), (7, 9)),
}
MAZE_SCALING = 4.0  # maze_size_scaling of every antmaze env
GOAL_RADIUS = 0.5  # success (and the relabelled reward) within 0.5 of the goal
EPISODE_STEPS = 1000  # --max_episode_steps of the data script
ACTION_NOISE = 0.2  # --noisy: N(0, 0.2) on every action
# task -> (maze, multi-start, goals: "eval" the g cell, "play" the data map's, "any" free cell)
TASKS: dict[str, tuple[str, bool, str]] = {
    "umaze": ("umaze", False, "eval"),
    "umaze-diverse": ("umaze", True, "any"),
    "medium-play": ("medium", True, "play"),
    "medium-diverse": ("medium", True, "any"),
    "large-play": ("large", True, "play"),
    "large-diverse": ("large", True, "any"),
}
NQ, NV, NU = 15, 14, 8  # the ant's qpos, qvel and actuator sizes
QPOS_NOISE = 0.1  # AntEnv.reset_model: U(-0.1, 0.1) on qpos, 0.1 N(0, 1) on qvel
_OGBENCH_MAZE_TYPE = {"umaze": "arena", "medium": "medium", "large": "large"}
# _get_best_next_rowcol's neighbour order: left, right, down, up
_NEIGHBOURS = ((0, -1), (0, 1), (1, 0), (-1, 0))

Cell = tuple[int, int]


def _check_maze(maze: str) -> None:
    if maze not in D4RL_MAZES:
        raise SuperbError(f"unknown D4RL ant maze '{maze}' (known: {', '.join(D4RL_MAZES)})")


def find_mark(maze: str, mark: str) -> Cell:
    """The cell of the evaluation map holding ``mark`` (``r`` or ``g``)."""
    _check_maze(maze)
    (cell,) = [
        (i, j) for i, row in enumerate(D4RL_MAZES[maze]) for j, c in enumerate(row) if c == mark
    ]
    return cell


EVAL_GOAL_CELLS: dict[str, Cell] = {maze: find_mark(maze, "g") for maze in D4RL_MAZES}


def maze_walls(maze: str) -> np.ndarray:
    """The maze's wall map, int64 (rows, columns): 1 a wall block, 0 free (r and g cells)."""
    _check_maze(maze)
    return np.array([[1 if c == "1" else 0 for c in row] for row in D4RL_MAZES[maze]], np.int64)


def cell_xy(cell: Cell) -> np.ndarray:
    """D4RL's ``_rowcol_to_xy`` without noise: (4 j - 4, 4 i - 4)."""
    return np.array([cell[1] * MAZE_SCALING - 4.0, cell[0] * MAZE_SCALING - 4.0])


def d4rl_cell(xy: np.ndarray) -> Cell:
    """D4RL's ``_xy_to_rowcol``: (int(1 + y / 4), int(1 + x / 4)), xy floored at 1e-4.

    Half a cell off the cells' walls (cell j's blocks span x in [4 j - 6, 4 j - 2]); D4RL's
    navigation steers with it, so the generator does too."""
    x, y = max(float(xy[0]), 1e-4), max(float(xy[1]), 1e-4)
    return int(1 + y / MAZE_SCALING), int(1 + x / MAZE_SCALING)


def next_cell(walls: np.ndarray, current: Cell, target: Cell) -> Cell:
    """``_get_best_next_rowcol``: the first cell found next to ``current`` by a BFS from
    ``target`` over free cells (neighbour order left, right, down, up); ``target`` when
    ``current`` is the target. ``current`` itself may be a wall (D4RL's cell of an ant near a
    wall can be)."""
    if current == target:
        return target
    height, width = walls.shape
    visited: set[Cell] = set()
    frontier = [target]
    while frontier:
        following: list[Cell] = []
        for cell in frontier:
            visited.add(cell)
            for di, dj in _NEIGHBOURS:
                neighbour = (cell[0] + di, cell[1] + dj)
                if neighbour == current:
                    return cell
                if not (0 <= neighbour[0] < height and 0 <= neighbour[1] < width):
                    continue
                if walls[neighbour] != 0 or neighbour in visited:
                    continue
                following.append(neighbour)
        frontier = following
    raise SuperbError(f"no path from cell {current} to cell {target}")


def d4rl_goal_noise(rng: np.random.Generator) -> np.ndarray:
    """D4RL's goal noise, added to a goal cell's xy: U(0, 1) + U(0, 0.5) per coordinate
    (``_rowcol_to_xy`` with ``add_random_noise``, then ``goal_sampler``'s own term)."""
    cell_noise = rng.uniform(0.0, 0.25 * MAZE_SCALING, size=2)
    sampler_noise = rng.uniform(0.0, 0.5, size=2) * 0.25 * MAZE_SCALING
    return cell_noise + sampler_noise


@functools.cache
def _d4rl_maze_class() -> type:
    """OGBench's ant maze class, built from a D4RL layout instead of OGBench's own maps.

    OGBench defines the class inside ``make_maze_env``; one small throwaway env gives it.
    """
    from ogbench.locomaze.maze import make_maze_env

    probe = discard_maze_xml(make_maze_env("ant", "maze", maze_type="arena"))
    probe.close()

    class D4RLLayoutAntMaze(type(probe)):  # type: ignore[misc]
        def __init__(
            self,
            walls: np.ndarray,
            start_ij: tuple[int, int],
            goal_ij: tuple[int, int],
            **kwargs: Any,
        ) -> None:
            self._d4rl_walls = walls
            self._d4rl_task = (start_ij, goal_ij)
            super().__init__(**kwargs)

        def update_tree(self, tree: Any) -> None:
            self.maze_map = self._d4rl_walls.copy()  # before the walls go into the XML
            super().update_tree(tree)

        def set_tasks(self) -> None:
            start_ij, goal_ij = self._d4rl_task
            self.task_infos = [
                {
                    "task_name": "task1",
                    "init_ij": start_ij,
                    "init_xy": self.ij_to_xy(start_ij),
                    "goal_ij": goal_ij,
                    "goal_xy": self.ij_to_xy(goal_ij),
                }
            ]

    return D4RLLayoutAntMaze


def make_ant_physics(maze: str) -> Any:
    """OGBench's ant in D4RL's ``maze`` (its walls; the OGBench env's own task is D4RL's
    reset and evaluation cells). Callers set the state and step ``do_simulation``."""
    _check_maze(maze)
    try:
        import ogbench  # noqa: F401
    except ImportError:
        raise SuperbError("D4RL's ant mazes need the 'ogbench' package") from None
    env = _d4rl_maze_class()(
        walls=maze_walls(maze),
        start_ij=find_mark(maze, "r"),
        goal_ij=find_mark(maze, "g"),
        maze_type=_OGBENCH_MAZE_TYPE[maze],
    )
    return discard_maze_xml(env)


# ----------------------------------------------------------------------------- collection


class _Episodes:
    """One physics env, the controller and the task's start and goal cells."""

    def __init__(self, task: str, noise: float, controller_path: str | None) -> None:
        from superb.data.generators.controller import SHIPPED_ANT_CONTROLLER, Controller

        self.maze, self.multi_start, goals = TASKS[task]
        self.walls = maze_walls(self.maze)
        free = [(int(i), int(j)) for i, j in np.argwhere(self.walls == 0)]
        if goals == "any":
            self.goal_cells, self.start_cells = free, free
        else:
            marked = DATA_GOAL_CELLS[self.maze]
            self.goal_cells = list(marked) if goals == "play" else [EVAL_GOAL_CELLS[self.maze]]
            # _get_reset_location: free cells of the data map, its g cells counted as walls
            self.start_cells = [cell for cell in free if cell not in DATA_GOAL_CELLS[self.maze]]
        self.noise = noise
        self.controller = Controller(controller_path or SHIPPED_ANT_CONTROLLER)
        self.physics = make_ant_physics(self.maze)
        self._next: dict[tuple[Cell, Cell], Cell] = {}

    def _waypoint_cell(self, current: Cell, target: Cell) -> Cell:
        key = (current, target)
        if key not in self._next:
            self._next[key] = next_cell(self.walls, current, target)
        return self._next[key]

    def _reset(self, rng: np.random.Generator) -> None:
        import mujoco

        env = self.physics.unwrapped
        mujoco.mj_resetData(env.model, env.data)
        qpos = env.init_qpos + rng.uniform(-QPOS_NOISE, QPOS_NOISE, size=NQ)
        qvel = env.init_qvel + QPOS_NOISE * rng.standard_normal(NV)
        if self.multi_start:
            cell = self.start_cells[rng.integers(len(self.start_cells))]
            qpos[:2] = np.maximum(cell_xy(cell) + rng.uniform(0.0, 1.0, size=2), 0.0)
        env.set_state(qpos, qvel)

    def episode(self, rng: np.random.Generator, steps: int) -> dict[str, np.ndarray]:
        env = self.physics.unwrapped
        self._reset(rng)
        goal_cell = self.goal_cells[rng.integers(len(self.goal_cells))]
        goal = np.maximum(cell_xy(goal_cell) + d4rl_goal_noise(rng), 0.0)
        target = d4rl_cell(goal)
        out = {
            "observations": np.zeros((steps, NQ + NV), np.float32),
            "actions": np.zeros((steps, NU), np.float32),
            "infos/qpos": np.zeros((steps, NQ), np.float32),
            "infos/qvel": np.zeros((steps, NV), np.float32),
        }
        final_xy = np.zeros((steps, 2))  # the xy after each step (for the rewards)
        action_noise = rng.normal(0.0, self.noise, size=(steps, NU))
        for t in range(steps):
            qpos, qvel = env.data.qpos[:NQ].copy(), env.data.qvel[:NV].copy()
            xy = qpos[:2]
            cell = self._waypoint_cell(d4rl_cell(xy), target)
            waypoint = goal if cell == target else cell_xy(cell) + rng.uniform(0.0, 1.0, size=2)
            direction = waypoint - xy
            direction = direction / (np.linalg.norm(direction) + 1e-6)
            inputs = np.concatenate([qpos[2:], qvel, direction])
            action = self.controller.sample(inputs, rng) + action_noise[t]
            action = np.clip(action, -1.0, 1.0)
            out["observations"][t] = np.concatenate([qpos, qvel])
            out["actions"][t] = action
            out["infos/qpos"][t] = qpos
            out["infos/qvel"][t] = qvel
            env.do_simulation(action, env.frame_skip)
            final_xy[t] = env.data.qpos[:2]
        out["infos/goal"] = np.repeat(goal[None].astype(np.float32), steps, axis=0)
        out["final_xy"] = final_xy
        return out

    def close(self) -> None:
        self.physics.close()


def generate_d4rl_antmaze(
    task: str,
    num_transitions: int,
    seed: int,
    *,
    progress: bool = True,
    noise: float = ACTION_NOISE,
    max_episode_steps: int = EPISODE_STEPS,
    controller_path: str | None = None,
) -> dict[str, np.ndarray]:
    """Generate a D4RL-procedure AntMaze dataset as raw arrays (procedure: module docstring).

    Args:
        task: ``umaze``, ``umaze-diverse``, ``medium-play``, ``medium-diverse``, ``large-play``
            or ``large-diverse``.
        num_transitions: at least this many rows; whole episodes are generated.
        seed: seeds everything (``np.random.default_rng(seed)``).
        progress: show a bar over episodes.
        noise: std of the Gaussian action noise (D4RL's ``--noisy``: 0.2).
        max_episode_steps: rows per episode (1000).
        controller_path: the controller's weights (default: the shipped one).
    """
    from superb.common.progress import progress_bar

    task = require_choice("task", task, tuple(TASKS))
    num_transitions = require_int("num_transitions", num_transitions, 1)
    seed = require_int("seed", seed, 0)
    noise = require_noise(noise)
    steps = require_int("max_episode_steps", max_episode_steps, 1)
    num_episodes = -(-num_transitions // steps)
    goal_rng, *episode_rngs = np.random.default_rng(seed).spawn(num_episodes + 1)
    maze = TASKS[task][0]
    eval_goal = np.maximum(cell_xy(EVAL_GOAL_CELLS[maze]) + d4rl_goal_noise(goal_rng), 0.0)
    collector = _Episodes(task, noise, controller_path)
    bar = progress_bar(
        total=num_episodes, desc=f"antmaze-{task} (D4RL)", unit="ep", disable=not progress
    )
    episodes = []
    try:
        for rng in episode_rngs:
            episodes.append(collector.episode(rng, steps))
            bar.update(1)
    finally:
        bar.close()
        collector.close()
    data = {key: np.concatenate([ep[key] for ep in episodes]) for key in episodes[0]}
    final_xy = data.pop("final_xy")
    reached = np.linalg.norm(final_xy - eval_goal, axis=1) <= GOAL_RADIUS
    data["rewards"] = reached.astype(np.float32)
    data["terminals"] = reached
    timeouts = np.zeros(len(reached), bool)
    timeouts[steps - 1 :: steps] = True
    data["timeouts"] = timeouts
    return data
