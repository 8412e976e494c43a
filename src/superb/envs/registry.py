"""Dataset names: how to get each one, how to evaluate on it, and how to score it.

Names this project generates (deterministic per size and seed, cached under ``$SUPERB_DATA``,
default ``~/.cache/superb``):

* ``pointmaze-{medium,large,giant}-{stitch,navigate}``: OGBench's procedure in OGBench's own
  ``pointmaze-*-v0`` environments (goal-conditioned data, no rewards), and their single-task
  variants ``...-singletask`` / ``...-singletask-taskK`` (default task 1) with OGBench's
  rewards ``success - 1`` and success states terminal. Scored as success rate in percent.
* ``maze2d-{umaze,medium,large}[-dense]``: the D4RL maze2d procedure in gymnasium-robotics'
  PointMaze; D4RL's reference scores.
* ``{hopper,halfcheetah,walker2d}-random``: a uniform random policy in the MuJoCo v5 envs;
  D4RL's reference scores.

Names read from the user's disk (never downloaded): D4RL names (``antmaze-umaze-v2``,
``hopper-medium-v2``, ...) from ``$SUPERB_DATA/d4rl/NAME.hdf5``; OGBench's released files
(``pointmaze-medium-stitch-v0``, ...) from ``~/.ogbench/data/NAME.npz`` (``-val`` too); Minari
ids (``D4RL/pointmaze/umaze-v2``) under ``$MINARI_DATASETS_PATH``; and any file path.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from superb.data.generators.maze_env import discard_maze_xml
from superb.data.trajectories import Trajectories
from superb.errors import DataError, SuperbError

__all__ = [
    "DatasetSpec",
    "EnvSpec",
    "cache_dir",
    "dataset_names",
    "load",
    "make_env",
    "make_vector_env",
    "normalized_score",
    "resolve",
]

# D4RL reference returns (normalized score = 100 (R - min) / (max - min)).
D4RL_REF: dict[str, tuple[float, float]] = {
    "antmaze": (0.0, 1.0),
    "maze2d-umaze": (23.85, 161.86),
    "maze2d-medium": (13.13, 277.39),
    "maze2d-large": (6.7, 273.99),
    "hopper": (-20.272305, 3234.3),
    "halfcheetah": (-280.178953, 12135.0),
    "walker2d": (1.629008, 4592.3),
}
MAZE2D_EPISODE = {"umaze": 300, "medium": 600, "large": 800}
MAZE2D_ENV = {
    "umaze": "PointMaze_UMaze-v3",
    "medium": "PointMaze_Medium-v3",
    "large": "PointMaze_Large-v3",
}
LOCOMOTION_ENV = {"hopper": "Hopper-v5", "halfcheetah": "HalfCheetah-v5", "walker2d": "Walker2d-v5"}
ANTMAZE_EPISODE = {"umaze": 700, "medium": 1000, "large": 1000}
POINTMAZE_EPISODE = {"stitch": 201, "navigate": 1001}


@dataclass(frozen=True)
class EnvSpec:
    """The evaluation environment of a dataset."""

    env_id: str
    max_episode_steps: int
    kwargs: dict[str, Any] = field(default_factory=dict)
    success_key: str | None = None  # info key that reports success (mazes)
    needs: str = "gymnasium"  # the package that registers env_id


@dataclass(frozen=True)
class DatasetSpec:
    name: str
    origin: str  # "generated" | "d4rl" | "ogbench" | "minari"
    description: str
    env: EnvSpec | None
    reward_transform: str = "identity"
    gamma: float = 0.99
    score: str = "success"  # "success": success rate in %; "d4rl": D4RL normalized score
    ref_scores: tuple[float, float] | None = None
    default_size: int = 1_000_000
    generator: Callable[..., dict[str, np.ndarray]] | None = None
    generator_kwargs: dict[str, Any] = field(default_factory=dict)
    base_name: str | None = None  # the generated dataset a single-task variant relabels
    task: int | None = None
    path: Path | None = None  # where a user's file is expected


def cache_dir() -> Path:
    return Path(os.environ.get("SUPERB_DATA", "~/.cache/superb")).expanduser()


def _pointmaze_generator(**kwargs: Any) -> dict[str, np.ndarray]:
    from superb.data.generators.pointmaze import generate_pointmaze

    return generate_pointmaze(**kwargs)


def _maze2d_generator(**kwargs: Any) -> dict[str, np.ndarray]:
    from superb.data.generators.maze2d import generate_maze2d

    return generate_maze2d(**kwargs)


def _locomotion_generator(**kwargs: Any) -> dict[str, np.ndarray]:
    from superb.data.generators.locomotion import generate_locomotion_random

    return generate_locomotion_random(**kwargs)


_POINTMAZE = re.compile(
    r"^pointmaze-(medium|large|giant)-(stitch|navigate)(-singletask(?:-task([1-5]))?)?$"
)
_MAZE2D = re.compile(r"^maze2d-(umaze|medium|large)(-dense)?$")
_LOCOMOTION = re.compile(r"^(hopper|halfcheetah|walker2d)-random$")
_D4RL = re.compile(
    r"^(antmaze-(umaze|umaze-diverse|medium-play|medium-diverse|large-play|large-diverse)-v[0-2]"
    r"|maze2d-(umaze|medium|large)(-dense)?-v1"
    r"|(hopper|halfcheetah|walker2d)-(random|medium|medium-replay|medium-expert|expert)-v2)$"
)
_OGBENCH = re.compile(
    r"^(point|ant|humanoid)maze-[a-z]+-[a-z]+(-singletask(-task[1-5])?)?-v0(-val)?$"
)


def resolve(name: str) -> DatasetSpec:
    """The spec of a dataset name; :class:`SuperbError` for an unknown one."""
    if m := _POINTMAZE.match(name):
        maze, kind, single, task = m.group(1), m.group(2), m.group(3), m.group(4)
        steps = POINTMAZE_EPISODE[kind] if maze != "giant" or kind == "stitch" else 2001
        base = f"pointmaze-{maze}-{kind}"
        task_id = int(task) if task else 1
        return DatasetSpec(
            name=name,
            origin="generated",
            description=f"OGBench-procedure point maze, {kind}, {steps - 1}-step episodes, "
            + (f"task {task_id}" if single else "goal-conditioned (no rewards)"),
            env=EnvSpec(
                f"pointmaze-{maze}-singletask-task{task_id}-v0",
                1000,
                success_key="success",
                needs="ogbench",
            )
            if single
            else None,
            reward_transform="identity",  # the single-task rewards are already success - 1
            gamma=0.997,
            score="success",
            default_size=1_000_000,
            generator=_pointmaze_generator,
            generator_kwargs={"maze": maze, "kind": kind},
            base_name=base if single else None,
            task=task_id if single else None,
        )
    if m := _MAZE2D.match(name):
        maze, dense = m.group(1), bool(m.group(2))
        return DatasetSpec(
            name=name,
            origin="generated",
            description=f"D4RL-procedure maze2d ({maze}, {'dense' if dense else 'sparse'})",
            env=EnvSpec(
                MAZE2D_ENV[maze],
                MAZE2D_EPISODE[maze],
                kwargs={"continuing_task": True, "reset_target": False}
                | ({"reward_type": "dense"} if dense else {}),
                success_key="success",
                needs="gymnasium_robotics",
            ),
            gamma=0.99,
            score="d4rl",
            ref_scores=D4RL_REF[f"maze2d-{maze}"],
            default_size={"umaze": 1_000_000, "medium": 2_000_000, "large": 4_000_000}[maze],
            generator=_maze2d_generator,
            generator_kwargs={"maze": maze, "reward": "dense" if dense else "sparse"},
        )
    if m := _LOCOMOTION.match(name):
        env = m.group(1)
        return DatasetSpec(
            name=name,
            origin="generated",
            description=f"uniform random policy in {LOCOMOTION_ENV[env]}",
            env=EnvSpec(LOCOMOTION_ENV[env], 1000),
            gamma=1.0,
            score="d4rl",
            ref_scores=D4RL_REF[env],
            generator=_locomotion_generator,
            generator_kwargs={"env": env},
        )
    if _D4RL.match(name):
        family = name.split("-")[0]
        if family == "maze2d":
            family = "-".join(name.split("-")[:2])
        antmaze = name.startswith("antmaze")
        return DatasetSpec(
            name=name,
            origin="d4rl",
            description="D4RL dataset read from disk",
            env=None,  # D4RL's own envs need mujoco-py; evaluation there is not supported
            reward_transform="antmaze" if antmaze else "identity",
            gamma=0.997 if antmaze else 1.0,
            score="d4rl",
            ref_scores=D4RL_REF[family],
            path=cache_dir() / "d4rl" / f"{name}.hdf5",
        )
    if _OGBENCH.match(name):
        return DatasetSpec(
            name=name,
            origin="ogbench",
            description="OGBench dataset read from disk",
            env=None,
            gamma=0.997,
            path=Path("~/.ogbench/data").expanduser() / f"{name}.npz",
        )
    if "/" in name and not Path(name).exists():
        return DatasetSpec(name=name, origin="minari", description="Minari dataset", env=None)
    raise SuperbError(f"unknown dataset '{name}' (see `superb data list`)")


def dataset_names() -> list[str]:
    """Every generated name (the file-based families are open-ended)."""
    names = []
    for maze in ("medium", "large", "giant"):
        for kind in ("stitch", "navigate"):
            names += [f"pointmaze-{maze}-{kind}", f"pointmaze-{maze}-{kind}-singletask"]
    names += [f"maze2d-{m}{d}" for m in ("umaze", "medium", "large") for d in ("", "-dense")]
    names += [f"{e}-random" for e in ("hopper", "halfcheetah", "walker2d")]
    return names


def cache_path(spec: DatasetSpec, size: int, seed: int) -> Path:
    base = spec.base_name or spec.name
    suffix = ".npz" if spec.generator is _pointmaze_generator else ".hdf5"
    return cache_dir() / "generated" / f"{base}-n{size}-s{seed}{suffix}"


def _write_raw(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Save a generator's raw arrays atomically, in OGBench npz or D4RL HDF5 layout."""
    from superb.common.atomic import atomic_path

    with atomic_path(path) as tmp:
        if path.suffix == ".npz":
            with tmp.open("wb") as handle:
                np.savez_compressed(handle, **arrays)
        else:
            import h5py

            with h5py.File(tmp, "w") as handle:
                for key, value in arrays.items():
                    handle.create_dataset(key, data=value, compression="gzip")


def is_available(spec: DatasetSpec, size: int | None = None, seed: int = 0) -> bool:
    if spec.origin == "generated":
        return cache_path(spec, size or spec.default_size, seed).exists()
    if spec.origin == "minari":
        from superb.data.minari_io import resolve_minari

        return resolve_minari(spec.name) is not None
    return spec.path is not None and spec.path.exists()


def generate(
    spec: DatasetSpec, size: int | None = None, seed: int = 0, *, progress: bool = True
) -> Path:
    """Generate a dataset into the cache (or reuse it); the cached file's path."""
    if spec.generator is None:
        raise SuperbError(f"'{spec.name}' is read from disk, not generated here")
    size = size or spec.default_size
    if size <= 0:
        raise SuperbError(f"size must be positive, got {size}")
    path = cache_path(spec, size, seed)
    if not path.exists():
        arrays = spec.generator(
            **spec.generator_kwargs, num_transitions=size, seed=seed, progress=progress
        )
        _write_raw(path, arrays)
    return path


def load(
    name_or_path: str, *, size: int | None = None, seed: int = 0, progress: bool = True
) -> tuple[Trajectories, DatasetSpec | None]:
    """A dataset by name or path, generating (and caching) it when it is one of ours."""
    from superb.data.io import read_dataset

    path = Path(name_or_path)
    if path.exists():
        return read_dataset(path), None
    spec = resolve(name_or_path)
    if spec.origin == "generated":
        data = read_dataset(generate(spec, size, seed, progress=progress))
        if spec.task is not None:
            data = _relabel_task(data, spec)
        return data.with_metadata(dataset=spec.name, seed=seed), spec
    if spec.origin == "minari":
        return read_dataset(spec.name, "minari"), spec
    assert spec.path is not None
    if not spec.path.exists():
        raise DataError(
            "file", f"not found: put the {spec.origin} file for '{spec.name}' there", str(spec.path)
        )
    return read_dataset(spec.path), spec


def task_goal(spec: DatasetSpec) -> tuple[np.ndarray, float]:
    """The goal xy and tolerance of a single-task maze, read from its evaluation env."""
    if spec.env is None or spec.task is None:
        raise SuperbError(f"'{spec.name}' has no single task")
    env = make_env(spec)
    try:
        env.reset(seed=0)
        unwrapped = env.unwrapped
        return np.asarray(unwrapped.cur_goal_xy, dtype=np.float64), float(unwrapped._goal_tol)
    finally:
        env.close()


def _relabel_task(data: Trajectories, spec: DatasetSpec) -> Trajectories:
    from superb.data.ogbench_npz import singletask_relabel

    goal, tolerance = task_goal(spec)
    return singletask_relabel(data, goal, tolerance, success_terminal=True)


def _import_env_package(needs: str) -> None:
    try:
        if needs == "ogbench":
            import ogbench  # noqa: F401
        elif needs == "gymnasium_robotics":
            import gymnasium as gym
            import gymnasium_robotics

            gym.register_envs(gymnasium_robotics)
    except ImportError:
        raise SuperbError(f"evaluating on this dataset needs the '{needs}' package") from None


def _maze2d_eval_env(spec: DatasetSpec) -> Any:
    """Gymnasium-Robotics' PointMaze with D4RL's fixed evaluation goal (the centre of its G
    cell, as the data's rewards use) and flat observations (x, y, vx, vy, as in the data);
    ``info['goal_distance']`` every step."""
    import gymnasium as gym

    from superb.data.generators.maze2d import (
        GOAL_CELLS,
        make_maze2d_env,
        maze2d_goal_xy,
        set_env_goal,
    )

    maze, reward = spec.generator_kwargs["maze"], spec.generator_kwargs["reward"]
    goal_cell = np.asarray(GOAL_CELLS[maze])
    goal_xy = maze2d_goal_xy(maze)

    class FixedGoal(gym.Wrapper):
        def __init__(self, env: Any) -> None:
            super().__init__(env)
            self.observation_space = env.observation_space["observation"]

        def _flat(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
            info["goal_distance"] = float(
                np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"])
            )
            return obs["observation"]

        def reset(self, *, seed: int | None = None, options: dict | None = None) -> Any:
            obs, info = self.env.reset(
                seed=seed, options={"goal_cell": goal_cell, **(options or {})}
            )
            set_env_goal(self.env, goal_xy)  # D4RL's exact goal: no reset noise on it
            obs["desired_goal"] = goal_xy.copy()
            return self._flat(obs, info), info

        def step(self, action: np.ndarray) -> Any:
            obs, reward_, terminated, truncated, info = self.env.step(action)
            return self._flat(obs, info), reward_, terminated, truncated, info

    assert spec.env is not None
    return FixedGoal(make_maze2d_env(maze, reward, spec.env.max_episode_steps))


def make_env(spec: DatasetSpec, **overrides: Any) -> Any:
    """The Gymnasium environment to evaluate a policy trained on ``spec``'s data."""
    import gymnasium as gym

    if spec.env is None:
        raise SuperbError(f"no evaluation environment is known for '{spec.name}'")
    _import_env_package(spec.env.needs)
    if spec.generator is _maze2d_generator:
        return _maze2d_eval_env(spec)
    kwargs = {**spec.env.kwargs, **overrides}
    env = gym.make(spec.env.env_id, max_episode_steps=spec.env.max_episode_steps, **kwargs)
    return discard_maze_xml(env)


def make_vector_env(spec: DatasetSpec, num_envs: int) -> Any:
    """``num_envs`` copies stepped together (one policy call per step for all episodes)."""
    import gymnasium as gym

    if spec.env is None:
        raise SuperbError(f"no evaluation environment is known for '{spec.name}'")
    _import_env_package(spec.env.needs)
    return gym.vector.SyncVectorEnv(
        [lambda: make_env(spec) for _ in range(num_envs)],
        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
    )


def normalized_score(spec: DatasetSpec, episode_return: float, success: float) -> float:
    """D4RL's normalized score, or the success rate in percent for success-scored tasks."""
    if spec.score == "success" or spec.ref_scores is None:
        return 100.0 * float(success)
    low, high = spec.ref_scores
    return 100.0 * (float(episode_return) - low) / (high - low)
