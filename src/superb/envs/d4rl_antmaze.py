"""D4RL AntMaze v2 evaluation without mujoco-py: OGBench's ant in D4RL's mazes, D4RL's protocol.

OGBench's ant (``ogbench/locomaze/assets/ant.xml``) is D4RL's (``d4rl/locomotion/assets/
ant.xml``): the same bodies, joints, geoms, 0.02 s RK4 steps and frame skip 5 (a 0.1 s control
step). D4RL's motors have gear 1 and ctrlrange ±30 behind ``NormalizedBoxEnv``, which maps an
action a in [-1, 1] to 30 a (clipped); OGBench's have gear 30 and ctrlrange ±1: the same torque,
30 clip(a, -1, 1). OGBench places cell (i, j) at (4 j - 4, 4 i - 4); D4RL at (4 j - torso_x,
4 i - torso_y) with the torso offset 4 x its reset cell, which is (1, 1) in all three mazes.
OGBench's medium and large maps are D4RL's ``BIG_MAZE`` and ``HARDEST_MAZE``; OGBench has no
U-maze, so every env here is built from D4RL's own layout (``D4RL_MAZES``, kept with the D4RL
data procedure in :mod:`superb.data.generators.d4rl_antmaze`).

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

from typing import Any

import gymnasium
import numpy as np

from superb.data.generators.d4rl_antmaze import (
    D4RL_MAZES,
    EVAL_GOAL_CELLS,
    GOAL_RADIUS,
    MAZE_SCALING,
    NQ,
    NU,
    NV,
    QPOS_NOISE,
    cell_xy,
    d4rl_goal_noise,
    make_ant_physics,
    maze_walls,
)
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

D4RL_START_XY = (0.0, 0.0)  # the reset cell's xy: the maze is shifted so the ant starts at 0
# The xy of each maze's g cell, before D4RL's goal noise (d4rl_goal_noise).
D4RL_EVAL_GOALS: dict[str, tuple[float, float]] = {
    maze: (float(cell_xy(cell)[0]), float(cell_xy(cell)[1]))
    for maze, cell in EVAL_GOAL_CELLS.items()
}
D4RL_EPISODE_STEPS: dict[str, int] = {"umaze": 700, "medium": 1000, "large": 1000}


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
        return np.concatenate([data.qpos[:NQ], data.qvel[:NV]]).astype(np.float64)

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
        qpos = unwrapped.init_qpos + rng.uniform(-QPOS_NOISE, QPOS_NOISE, size=NQ)
        qvel = unwrapped.init_qvel + QPOS_NOISE * rng.standard_normal(NV)
        unwrapped.set_state(qpos, qvel)
        unwrapped.set_goal(goal_xy=self._goal.copy())  # OGBench's goal (and its marker)
        self._elapsed = 0
        info = {"goal": self.goal, "goal_distance": self.goal_distance()}
        return self.current_observation(), info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._goal is None:
            raise SuperbError("call reset() before step()")
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (NU,):
            raise SuperbError(f"the ant's action has shape ({NU},), got {action.shape}")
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
    if maze not in D4RL_MAZES:
        raise SuperbError(f"unknown D4RL ant maze '{maze}' (known: {', '.join(D4RL_MAZES)})")
    if max_episode_steps is None:
        max_episode_steps = D4RL_EPISODE_STEPS[maze]
    if isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, int | np.integer):
        raise SuperbError(f"max_episode_steps must be an integer, got {max_episode_steps!r}")
    if max_episode_steps < 1:
        raise SuperbError(f"max_episode_steps must be >= 1, got {max_episode_steps}")
    env = make_ant_physics(maze)
    return D4RLAntMazeEnv(env, maze, int(max_episode_steps), seed)
