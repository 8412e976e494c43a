"""D4RL AntMaze v2 evaluation without mujoco-py: OGBench's ant in D4RL's mazes, D4RL's protocol.

OGBench's ant (``ogbench/locomaze/assets/ant.xml``) is D4RL's (``d4rl/locomotion/assets/
ant.xml``): the same bodies, joints, geoms, 0.02 s RK4 steps and frame skip 5 (a 0.1 s control
step). D4RL's motors have gear 1 and ctrlrange ±30 behind ``NormalizedBoxEnv``, which maps an
action a in [-1, 1] to 30 a (clipped); OGBench's have gear 30 and ctrlrange ±1: the same torque,
30 clip(a, -1, 1). OGBench places cell (i, j) at (4 j - 4, 4 i - 4); D4RL at (4 j - torso_x,
4 i - torso_y) with the torso offset 4 x its reset cell, which is (1, 1) in all three mazes.
OGBench's medium and large maps are D4RL's ``BIG_MAZE`` and ``HARDEST_MAZE``; OGBench has no
U-maze, so every env here is built from D4RL's own layout (``D4RL_MAZES``).

D4RL's evaluation envs (``antmaze-*-v2``: the ``*_MAZE_TEST`` maps, ``eval=True``,
``v2_resets=True``, sparse reward), followed here:

* reset (``AntEnv.reset_model``, ``non_zero_reset=False``): qpos = init_qpos + U(-0.1, 0.1)
  on all 15 coordinates, qvel = 0.1 N(0, 1) on all 14; the ant's xy starts near (0, 0);
* goal, drawn anew at every reset (``v2_resets``; ``MazeEnv.goal_sampler`` on the map's single
  ``g`` cell): cell xy + U(0, 1) (``_rowcol_to_xy(add_random_noise=True)``) + U(0, 0.5), per
  coordinate, then ``max(., 0)``;
* step (``GoalReachingEnv.step``): reward 1 and done when ||xy - goal|| <= 0.5 after the step,
  else reward 0; the observation is qpos[:15] + qvel[:14] (``expose_all_qpos=True``; no goal
  in it, ``eval=True``), float64;
* episodes of 700 steps (umaze) or 1000 (medium, large); score = 100 x success.

All of D4RL's noise came from the global ``np.random`` and mujoco-py's seeding; here it comes
from the env's own generator, seeded by ``reset(seed=...)`` (or by ``seed`` at construction).
What stays different from D4RL: the MuJoCo version (3.x or later here, 2.x under mujoco-py), so
trajectories agree in law and model, not bit for bit.
"""

from __future__ import annotations

import functools
from typing import Any

import gymnasium
import numpy as np

from superb.data.generators.maze_env import discard_maze_xml
from superb.errors import SuperbError

__all__ = [
    "D4RL_EPISODE_STEPS",
    "D4RL_EVAL_GOALS",
    "D4RL_MAZES",
    "D4RL_START_XY",
    "GOAL_RADIUS",
    "MAZE_SCALING",
    "D4RLAntMazeEnv",
    "d4rl_goal_noise",
    "make_d4rl_antmaze_env",
    "maze_walls",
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
MAZE_SCALING = 4.0  # maze_size_scaling of every antmaze-*-v2
GOAL_RADIUS = 0.5  # GoalReachingEnv.step: success (and done) when ||xy - goal|| <= 0.5
D4RL_START_XY = (0.0, 0.0)  # the reset cell's xy: the maze is shifted so the ant starts at 0
# The xy of each maze's g cell, before D4RL's goal noise (d4rl_goal_noise).
D4RL_EVAL_GOALS: dict[str, tuple[float, float]] = {
    "umaze": (0.0, 8.0),
    "medium": (20.0, 20.0),
    "large": (32.0, 24.0),
}
D4RL_EPISODE_STEPS: dict[str, int] = {"umaze": 700, "medium": 1000, "large": 1000}

_NQ, _NV, _NU = 15, 14, 8  # the ant's qpos, qvel and actuator sizes
_QPOS_NOISE = 0.1  # AntEnv.reset_model: U(-0.1, 0.1) on qpos, 0.1 N(0, 1) on qvel
_OGBENCH_MAZE_TYPE = {"umaze": "arena", "medium": "medium", "large": "large"}


def _check_maze(maze: str) -> None:
    if maze not in D4RL_MAZES:
        raise SuperbError(f"unknown D4RL ant maze '{maze}' (known: {', '.join(D4RL_MAZES)})")


def _find(maze: str, mark: str) -> tuple[int, int]:
    (cell,) = [
        (i, j) for i, row in enumerate(D4RL_MAZES[maze]) for j, c in enumerate(row) if c == mark
    ]
    return cell


def maze_walls(maze: str) -> np.ndarray:
    """The maze's wall map, int64 (rows, columns): 1 a wall block, 0 free (r and g cells)."""
    _check_maze(maze)
    return np.array([[1 if c == "1" else 0 for c in row] for row in D4RL_MAZES[maze]], np.int64)


def d4rl_goal_noise(rng: np.random.Generator) -> np.ndarray:
    """D4RL's goal noise, added to the g cell's xy: U(0, 1) + U(0, 0.5) per coordinate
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


class D4RLAntMazeEnv(gymnasium.Wrapper):
    """OGBench's ant in a D4RL maze with D4RL's evaluation protocol (see the module's doc).

    ``reset`` returns the observation and ``info`` with ``goal`` and ``goal_distance``; ``step``
    returns reward 1.0 on success else 0.0, ``terminated`` on success (D4RL's eval envs end the
    episode there), ``truncated`` at ``max_episode_steps``, and ``info`` with ``success``
    (bool), ``goal_distance``, ``xy`` and ``goal``. Actions are clipped to [-1, 1].
    """

    def __init__(
        self, env: Any, maze: str, max_episode_steps: int, seed: int | None = None
    ) -> None:
        super().__init__(env)
        self.maze = maze
        self.max_episode_steps = max_episode_steps
        self._goal_cell_xy = np.asarray(D4RL_EVAL_GOALS[maze], dtype=np.float64)
        self._rng = np.random.default_rng(seed)
        self._goal: np.ndarray | None = None
        self._elapsed = 0

    @property
    def goal(self) -> np.ndarray:
        """This episode's goal xy (D4RL's evaluation goal with its noise)."""
        if self._goal is None:
            raise SuperbError("the env has no goal before its first reset()")
        return self._goal.copy()

    def current_observation(self) -> np.ndarray:
        """D4RL's observation of the simulator's state: qpos[:15] then qvel[:14], float64."""
        data = self.env.unwrapped.data
        return np.concatenate([data.qpos[:_NQ], data.qvel[:_NV]]).astype(np.float64)

    def goal_distance(self) -> float:
        """||xy - goal|| of the simulator's state."""
        return float(np.linalg.norm(self.env.unwrapped.data.qpos[:2] - self.goal))

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        import mujoco

        if seed is not None:
            self._rng = np.random.default_rng(seed)
        unwrapped = self.env.unwrapped
        rng = self._rng
        # AntMazeEnv.reset: the goal first (set_target), then MujocoEnv.reset.
        goal = self._goal_cell_xy + d4rl_goal_noise(rng)
        self._goal = np.maximum(goal, 0.0)
        mujoco.mj_resetData(unwrapped.model, unwrapped.data)  # mujoco-py's sim.reset()
        qpos = unwrapped.init_qpos + rng.uniform(-_QPOS_NOISE, _QPOS_NOISE, size=_NQ)
        qvel = unwrapped.init_qvel + _QPOS_NOISE * rng.standard_normal(_NV)
        unwrapped.set_state(qpos, qvel)
        unwrapped.set_goal(goal_xy=self._goal.copy())  # OGBench's goal (and its marker)
        self._elapsed = 0
        info = {"goal": self.goal, "goal_distance": self.goal_distance()}
        return self.current_observation(), info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._goal is None:
            raise SuperbError("call reset() before step()")
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (_NU,):
            raise SuperbError(f"the ant's action has shape ({_NU},), got {action.shape}")
        unwrapped = self.env.unwrapped
        unwrapped.do_simulation(np.clip(action, -1.0, 1.0), unwrapped.frame_skip)
        self._elapsed += 1
        distance = self.goal_distance()
        success = distance <= GOAL_RADIUS
        truncated = self._elapsed >= self.max_episode_steps
        info = {
            "success": success,
            "goal_distance": distance,
            "xy": unwrapped.data.qpos[:2].copy(),
            "goal": self.goal,
        }
        return self.current_observation(), float(success), success, truncated, info


def make_d4rl_antmaze_env(
    maze: str, seed: int | None = None, max_episode_steps: int | None = None
) -> D4RLAntMazeEnv:
    """The evaluation env of D4RL's ``antmaze-{maze}-*-v2`` (maze: umaze, medium or large).

    ``seed`` seeds the start and goal noise of the first reset that passes no seed of its own;
    ``reset(seed=...)`` reseeds it. ``max_episode_steps`` defaults to D4RL's (700 or 1000).
    """
    _check_maze(maze)
    if max_episode_steps is None:
        max_episode_steps = D4RL_EPISODE_STEPS[maze]
    if isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, int | np.integer):
        raise SuperbError(f"max_episode_steps must be an integer, got {max_episode_steps!r}")
    if max_episode_steps < 1:
        raise SuperbError(f"max_episode_steps must be >= 1, got {max_episode_steps}")
    try:
        import ogbench  # noqa: F401
    except ImportError:
        raise SuperbError("evaluating on D4RL AntMaze needs the 'ogbench' package") from None
    env = _d4rl_maze_class()(
        walls=maze_walls(maze),
        start_ij=_find(maze, "r"),
        goal_ij=_find(maze, "g"),
        maze_type=_OGBENCH_MAZE_TYPE[maze],
    )
    discard_maze_xml(env)
    return D4RLAntMazeEnv(env, maze, int(max_episode_steps), seed)
