"""Dataset names: where each comes from, its label defaults and how it is evaluated and scored.

The registry is a table (:data:`FAMILIES`): one row per family of names, a regular expression
with named groups, and the fields that follow from them. Names this project generates
(deterministic per size and seed, cached under ``$SUPERB_DATA``, default ``~/.cache/superb``):

* ``pointmaze-{medium,large,giant}-{stitch,navigate}``: OGBench's procedure in OGBench's own
  ``pointmaze-*-v0`` environments (goal-conditioned data, no rewards), and their single-task
  variants ``...-singletask`` / ``...-singletask-taskK`` (default task 1) with OGBench's
  rewards ``success - 1`` and success states terminal. Scored as success rate in percent.
* ``antmaze-{medium,large,giant}-{stitch,navigate}[-singletask[-taskK]]``: the same procedure
  with the ant, steered by this project's SAC controller (shipped in the package, retrained by
  ``superb data train-controller ant``) towards the oracle's subgoals, action noise 0.2.
* ``antmaze-{umaze,umaze-diverse,medium-play,medium-diverse,large-play,large-diverse}``: D4RL's
  AntMaze procedure with the same controller (:mod:`superb.data.generators.d4rl_antmaze`), in
  D4RL's file layout, evaluated by D4RL's v2 protocol; D4RL's reference scores.
* ``maze2d-{umaze,medium,large}[-dense]``: the D4RL maze2d procedure in gymnasium-robotics'
  PointMaze; D4RL's reference scores.
* ``{hopper,halfcheetah,walker2d}-random``: a uniform random policy in the MuJoCo v5 envs;
  D4RL's reference scores.

Names read from the user's disk (never downloaded): D4RL names (``antmaze-umaze-v2``,
``hopper-medium-v2``, ...) from ``$SUPERB_DATA/d4rl/NAME.hdf5``, else from D4RL's own download
folder under D4RL's file name (``$D4RL_DATASET_DIR``, default ``~/.d4rl/datasets``:
``hopper_medium-v2.hdf5``, ``Ant_maze_u-maze_noisy_multistart_False_multigoal_False_sparse_``
``fixed.hdf5``, ...); the D4RL Gym names are evaluated in Gymnasium MuJoCo
(:mod:`superb.data.generators.gym_v2`). OGBench's released files
(``pointmaze-medium-stitch-v0``, ...) from ``~/.ogbench/data/NAME.npz`` (``-val`` too);
Minari ids (``D4RL/pointmaze/umaze-v2``) under ``$MINARI_DATASETS_PATH``; and any file path.

Loading (and generating) a dataset by name is :mod:`superb.envs.datasets`, environment
construction :mod:`superb.envs.make`, scores :mod:`superb.envs.scoring`.
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from superb.data.generators.locomotion import D4RL_GYM_ENV_IDS
from superb.envs.scoring import D4RL_REF
from superb.errors import SuperbError

__all__ = [
    "FAMILIES",
    "DatasetSpec",
    "EnvSpec",
    "cache_dir",
    "cache_path",
    "dataset_names",
    "generate",
    "looks_like_path",
    "resolve",
]


@dataclass(frozen=True)
class EnvSpec:
    """The evaluation environment of a dataset."""

    env_id: str
    max_episode_steps: int
    kwargs: dict[str, Any] = field(default_factory=dict)
    success_key: str | None = None  # info key that reports success (mazes)
    needs: str = "gymnasium"  # the package that registers env_id
    builder: str = "gymnasium"  # how superb.envs.make builds it: gymnasium | maze2d | d4rl_gym
    observation_dim: int | None = None  # when known: what a dataset's observations must have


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
    generator: str | None = None  # a key of GENERATORS
    generator_kwargs: dict[str, Any] = field(default_factory=dict)
    base_name: str | None = None  # the generated dataset a single-task variant relabels
    task: int | None = None
    path: Path | None = None  # where a user's file is expected (the first of search_paths)
    search_paths: tuple[Path, ...] = ()  # every place a user's file is looked for, in order
    source_url: str | None = None  # where the file's publisher serves it (never fetched here)
    # The IQL column's rewards: "same" as the labels', or "locomotion" (IQL's Gym scaling,
    # rewards x 1000 / (max - min trajectory return); superb.core.returns.scale_by_return_range).
    iql_rewards: str = "same"


def cache_dir() -> Path:
    return Path(os.environ.get("SUPERB_DATA", "~/.cache/superb")).expanduser()


def portable_path(path: str | Path) -> str:
    """``path`` as a record that reads the same on another machine: ``$SUPERB_DATA/...``
    inside the data folder (generated sets, behaviour runs), otherwise as given."""
    root = cache_dir().resolve()
    resolved = Path(path).expanduser().resolve()
    if resolved.is_relative_to(root):
        return f"$SUPERB_DATA/{resolved.relative_to(root).as_posix()}"
    return str(path)


# ------------------------------------------------------------------------ generators
def _pointmaze_generator(**kwargs: Any) -> dict[str, np.ndarray]:
    from superb.data.generators.pointmaze import generate_pointmaze

    return generate_pointmaze(**kwargs)


def _antmaze_generator(**kwargs: Any) -> dict[str, np.ndarray]:
    from superb.data.generators.pointmaze import ANT_ACTION_NOISE, generate_locomaze

    return generate_locomaze("ant", noise=ANT_ACTION_NOISE, **kwargs)


def _d4rl_antmaze_generator(**kwargs: Any) -> dict[str, np.ndarray]:
    from superb.data.generators.d4rl_antmaze import generate_d4rl_antmaze

    return generate_d4rl_antmaze(**kwargs)


def _maze2d_generator(**kwargs: Any) -> dict[str, np.ndarray]:
    from superb.data.generators.maze2d import generate_maze2d

    return generate_maze2d(**kwargs)


def _locomotion_generator(**kwargs: Any) -> dict[str, np.ndarray]:
    from superb.data.generators.locomotion import generate_locomotion_random

    return generate_locomotion_random(**kwargs)


def _gym_policy_generator(**kwargs: Any) -> dict[str, np.ndarray]:
    from superb.data.generators.gym_policy import generate_policy_data

    return generate_policy_data(**kwargs)


def _gym_medium_expert_generator(
    env: str, num_transitions: int, seed: int, progress: bool = True
) -> dict[str, np.ndarray]:
    """D4RL's ``medium-expert``: the sets ``{env}-medium`` and ``{env}-expert`` made here at
    half the size and the same seed (the cache's files, made there first when missing), each
    cut back to its complete episodes."""
    from superb.data.generators.gym_policy import medium_expert_data
    from superb.data.raw_arrays import read_raw

    if num_transitions < 2:
        raise SuperbError(f"{env}-medium-expert needs at least 2 transitions, one per half")
    halves = [
        read_raw(generate(resolve(f"{env}-{part}"), num_transitions // 2, seed, progress=progress))
        for part in ("medium", "expert")
    ]
    return medium_expert_data(*halves)


def behaviour_run_dir(env: str, seed: int) -> Path:
    """Where ``superb data train-behaviour ENV --seed S`` trains by default, and where
    ``ENV-medium-replay`` (seed S) reads the run's replay buffer."""
    return cache_dir() / "behaviour" / f"{env}-seed{seed}"


def _gym_replay_generator(
    env: str, num_transitions: int, seed: int, progress: bool = True
) -> dict[str, np.ndarray]:
    from superb.data.generators.gym_policy import medium_replay_data
    from superb.errors import DataError

    folder = behaviour_run_dir(env, seed)
    if not (folder / "medium.json").exists():
        raise DataError(
            "medium.json",
            f"no training run with a medium policy here; make one with 'superb data "
            f"train-behaviour {env} --seed {seed} --until-medium' (it stops at the medium "
            "policy, with the buffer up to it)",
            str(folder),
        )
    return medium_replay_data(folder, limit=num_transitions)


# generator key -> (function, cache file suffix: the layout it writes)
GENERATORS: dict[str, tuple[Callable[..., dict[str, np.ndarray]], str]] = {
    "pointmaze": (_pointmaze_generator, ".npz"),
    "antmaze": (_antmaze_generator, ".npz"),
    "d4rl_antmaze": (_d4rl_antmaze_generator, ".hdf5"),
    "maze2d": (_maze2d_generator, ".hdf5"),
    "locomotion": (_locomotion_generator, ".hdf5"),
    "gym_policy": (_gym_policy_generator, ".hdf5"),
    "gym_medium_expert": (_gym_medium_expert_generator, ".hdf5"),
    "gym_replay": (_gym_replay_generator, ".hdf5"),
}

# ------------------------------------------------------------------------ the table
MAZE2D_EPISODE = {"umaze": 300, "medium": 600, "large": 800}
MAZE2D_ENV = {
    "umaze": "PointMaze_UMaze-v3",
    "medium": "PointMaze_Medium-v3",
    "large": "PointMaze_Large-v3",
}
MAZE2D_SIZE = {"umaze": 1_000_000, "medium": 2_000_000, "large": 4_000_000}
LOCOMOTION_ENV = {"hopper": "Hopper-v5", "halfcheetah": "HalfCheetah-v5", "walker2d": "Walker2d-v5"}
POINTMAZE_EPISODE = {"stitch": 201, "navigate": 1001}
LOCOMAZE_OBSERVATION_DIM = {"point": 2, "ant": 29}
D4RL_ANTMAZE_TASKS = (
    "umaze",
    "umaze-diverse",
    "medium-play",
    "medium-diverse",
    "large-play",
    "large-diverse",
)


def _locomaze(body: str, g: dict[str, str]) -> dict[str, Any]:
    maze, kind, single = g["maze"], g["kind"], g["single"]
    steps = POINTMAZE_EPISODE[kind] if maze != "giant" or kind == "stitch" else 2001
    task = int(g["task"]) if g["task"] else 1
    env = EnvSpec(
        f"{body}maze-{maze}-singletask-task{task}-v0",
        1000,
        success_key="success",
        needs="ogbench",
        observation_dim=LOCOMAZE_OBSERVATION_DIM[body],
    )
    how = "" if body == "point" else " (the shipped SAC controller, action noise 0.2)"
    return {
        "description": f"OGBench-procedure {body} maze{how}, {kind}, {steps - 1}-step episodes, "
        + (f"task {task}" if single else "goal-conditioned (no rewards)"),
        "env": env if single else None,
        "generator_kwargs": {"maze": maze, "kind": kind},
        "base_name": f"{body}maze-{maze}-{kind}" if single else None,
        "task": task if single else None,
    }


def _pointmaze(g: dict[str, str], name: str) -> dict[str, Any]:
    return _locomaze("point", g)


def _antmaze(g: dict[str, str], name: str) -> dict[str, Any]:
    return _locomaze("ant", g)


def _maze2d(g: dict[str, str], name: str) -> dict[str, Any]:
    maze, dense = g["maze"], bool(g["dense"])
    kwargs = {"continuing_task": True, "reset_target": False} | (
        {"reward_type": "dense"} if dense else {}
    )
    return {
        "description": f"D4RL-procedure maze2d ({maze}, {'dense' if dense else 'sparse'})",
        "env": EnvSpec(
            MAZE2D_ENV[maze],
            MAZE2D_EPISODE[maze],
            kwargs=kwargs,
            success_key="success",
            needs="gymnasium_robotics",
            builder="maze2d",
        ),
        "ref_scores": D4RL_REF[f"maze2d-{maze}" + ("-dense" if dense else "")],
        "default_size": MAZE2D_SIZE[maze],
        "generator_kwargs": {"maze": maze, "reward": "dense" if dense else "sparse"},
    }


def _locomotion(g: dict[str, str], name: str) -> dict[str, Any]:
    env = g["env"]
    return {
        "description": f"uniform random policy in {LOCOMOTION_ENV[env]}",
        "env": EnvSpec(LOCOMOTION_ENV[env], 1000),
        "ref_scores": D4RL_REF[env],
        "generator_kwargs": {"env": env},
    }


# the Gym names made here, in D4RL's order (random: a uniform policy; the rest: SAC's)
GYM_TASKS = ("random", "medium", "medium-replay", "expert", "medium-expert")
# medium-replay's size is at most this: the whole buffer up to the medium policy
MEDIUM_REPLAY_ALL = 2_000_000


def _gym_procedure(g: dict[str, str], name: str) -> dict[str, Any]:
    env, task = g["env"], g["task"]
    if task == "medium-replay":
        how = "the replay buffer of the medium policy's SAC run up to that policy"
        fields: dict[str, Any] = {
            "generator": "gym_replay",
            "default_size": MEDIUM_REPLAY_ALL,
            "generator_kwargs": {"env": env},
        }
    elif task == "medium-expert":
        how = "the medium and expert datasets' complete episodes, concatenated"
        fields = {
            "generator": "gym_medium_expert",
            "default_size": 2_000_000,
            "generator_kwargs": {"env": env},
        }
    else:
        how = f"1M steps of the shipped {task} SAC policy, sampled actions"
        fields = {
            "generator": "gym_policy",
            "default_size": 1_000_000,
            "generator_kwargs": {"env": env, "level": task},
        }
    return (
        _d4rl_labels(env)
        | fields
        | {
            "description": f"D4RL-procedure {env}-{task} made here ({how}), evaluated in "
            f"D4RL v2's {D4RL_GYM_ENV[env]}",
            "env": _d4rl_gym_env(env),
        }
    )


# D4RL's own file for each name: ``d4rl/offline_env.py`` keeps downloads in ``DATASET_PATH``
# = ``os.environ.get('D4RL_DATASET_DIR', os.path.expanduser('~/.d4rl/datasets'))`` under the
# last part of the env's ``dataset_url`` (``filepath_from_url``). The URLs: ``d4rl/infos.py``
# (Gym v2: ``gym_mujoco_v2/%s.hdf5`` % ``env + '_' + dset.replace('-', '_') + '-v2'``) and the
# ``dataset_url`` of each id registered in ``d4rl/locomotion/__init__.py`` (AntMaze) and
# ``d4rl/pointmaze/__init__.py`` (maze2d).
D4RL_URL = "http://rail.eecs.berkeley.edu/datasets/offline_rl"
D4RL_DOWNLOADS = "~/.d4rl/datasets"
# AntMaze: the file's maze word and suffix per version, (multistart, multigoal) per task kind.
ANTMAZE_FILES = {
    "v0": ("ant_maze_new", {"umaze": "u-maze", "medium": "big-maze", "large": "hardest-maze"}, ""),
    "v1": ("ant_maze_v1", {"umaze": "umaze", "medium": "medium", "large": "large"}, ""),
    "v2": (
        "ant_maze_v2",
        {"umaze": "u-maze", "medium": "big-maze", "large": "hardest-maze"},
        "_fixed",
    ),
}
# d4rl/locomotion/__init__.py: max_episode_steps of the antmaze-*-v2 ids
ANTMAZE_EPISODE_STEPS = {"umaze": 700, "medium": 1000, "large": 1000}
ANTMAZE_STARTS_GOALS = {"": (False, False), "diverse": (True, True), "play": (True, False)}
# The D4RL Gym names' evaluation envs (superb.data.generators.gym_v2): D4RL v2's envs are
# gym's v2 classes (mujoco-py, gym/envs/mujoco/{hopper,walker2d,half_cheetah}.py), which
# Gymnasium's v4 envs reproduce on the ``mujoco`` bindings; HalfCheetah-v5 equals
# HalfCheetah-v4, while Hopper-v5 and Walker2d-v5 drop the healthy reward of the step that ends
# the episode, and Walker2d-v5 gives the right foot friction 1.9 (0.9 in v2 to v4).
D4RL_GYM_ENV = D4RL_GYM_ENV_IDS
D4RL_GYM_OBSERVATION_DIM = {"hopper": 11, "halfcheetah": 17, "walker2d": 17}


def d4rl_downloads() -> Path:
    """D4RL's own download folder (``d4rl/offline_env.py``'s ``DATASET_PATH``)."""
    return Path(os.environ.get("D4RL_DATASET_DIR") or D4RL_DOWNLOADS).expanduser()


def _d4rl_paths(name: str, folder: str, file: str) -> dict[str, Any]:
    here = cache_dir() / "d4rl" / f"{name}.hdf5"
    theirs = d4rl_downloads() / file
    paths = (here,) if theirs == here else (here, theirs)
    return {"path": here, "search_paths": paths, "source_url": f"{D4RL_URL}/{folder}/{file}"}


def _d4rl_labels(family: str) -> dict[str, Any]:
    """The paper's label defaults: AntMaze r - 1 with gamma 0.997, the rest as they are."""
    antmaze = family == "antmaze"
    return {
        "reward_transform": "antmaze" if antmaze else "identity",
        "gamma": 0.997 if antmaze else 1.0,
        "ref_scores": D4RL_REF[family],
    }


def _d4rl_antmaze_env(maze: str) -> EnvSpec:
    """D4RL's v2 evaluation protocol (superb.envs.d4rl_antmaze) for ``maze``."""
    return EnvSpec(
        f"d4rl-antmaze-{maze}",
        ANTMAZE_EPISODE_STEPS[maze],
        kwargs={"maze": maze},
        success_key="success",
        needs="ogbench",
        builder="d4rl_antmaze",
        observation_dim=29,
    )


def _d4rl_antmaze(g: dict[str, str], name: str) -> dict[str, Any]:
    folder, mazes, suffix = ANTMAZE_FILES[g["version"]]
    maze, _, kind = g["task"].partition("-")
    starts, goals = ANTMAZE_STARTS_GOALS[kind]
    file = f"Ant_maze_{mazes[maze]}_noisy_multistart_{starts}_multigoal_{goals}_sparse{suffix}.hdf5"
    fields = _d4rl_labels("antmaze") | _d4rl_paths(name, folder, file)
    if g["version"] == "v2":
        fields |= {
            "env": _d4rl_antmaze_env(maze),
            "description": "D4RL dataset read from disk, evaluated by D4RL's AntMaze v2 "
            "protocol on OGBench's ant maze (D4RL's physics and layout)",
        }
    return fields


def _d4rl_procedure_antmaze(g: dict[str, str], name: str) -> dict[str, Any]:
    maze = g["task"].partition("-")[0]
    return _d4rl_labels("antmaze") | {
        "description": "D4RL-procedure AntMaze (the shipped SAC controller along D4RL's "
        "waypoints, sampled actions + noise 0.2), evaluated by D4RL's v2 protocol",
        "env": _d4rl_antmaze_env(maze),
        "generator_kwargs": {"task": g["task"]},
    }


def _d4rl_maze2d(g: dict[str, str], name: str) -> dict[str, Any]:
    file = f"maze2d-{g['maze']}-{'dense' if g['dense'] else 'sparse'}-v1.hdf5"
    family = f"maze2d-{g['maze']}" + ("-dense" if g["dense"] else "")
    return _d4rl_labels(family) | _d4rl_paths(name, "maze2d", file)


def _d4rl_gym_env(env: str) -> EnvSpec:
    """D4RL v2's Gym env (superb.data.generators.gym_v2) for ``env``."""
    return EnvSpec(
        D4RL_GYM_ENV[env],
        1000,  # d4rl/gym_mujoco/__init__.py: max_episode_steps=1000
        needs="mujoco",
        builder="d4rl_gym",
        observation_dim=D4RL_GYM_OBSERVATION_DIM[env],
    )


def _d4rl_gym(g: dict[str, str], name: str) -> dict[str, Any]:
    env, task = g["env"], g["task"]
    file = f"{env}_{task.replace('-', '_')}-v2.hdf5"
    spec = _d4rl_gym_env(env)
    return (
        _d4rl_labels(env)
        | _d4rl_paths(name, "gym_mujoco_v2", file)
        | {
            "description": f"D4RL dataset read from disk, evaluated in {spec.env_id} "
            "(D4RL v2's observations and rewards)",
            "env": spec,
        }
    )


def _ogbench(g: dict[str, str], name: str) -> dict[str, Any]:
    path = Path("~/.ogbench/data").expanduser() / f"{name}.npz"
    return {"path": path, "search_paths": (path,)}


@dataclass(frozen=True)
class Family:
    """One row of the registry: names matching ``pattern`` and their fixed fields; ``derive``
    gives the fields that depend on the name's groups."""

    pattern: str
    fields: dict[str, Any]
    derive: Callable[[dict[str, str], str], dict[str, Any]]


FAMILIES: tuple[Family, ...] = (
    Family(
        r"^pointmaze-(?P<maze>medium|large|giant)-(?P<kind>stitch|navigate)"
        r"(?P<single>-singletask(?:-task(?P<task>[1-5]))?)?$",
        # the single-task rewards are already success - 1: no transform
        {"origin": "generated", "generator": "pointmaze", "gamma": 0.997, "score": "success"},
        _pointmaze,
    ),
    Family(
        r"^antmaze-(?P<maze>medium|large|giant)-(?P<kind>stitch|navigate)"
        r"(?P<single>-singletask(?:-task(?P<task>[1-5]))?)?$",
        # OGBench's procedure with this project's controller; rewards success - 1 as above
        {"origin": "generated", "generator": "antmaze", "gamma": 0.997, "score": "success"},
        _antmaze,
    ),
    Family(
        r"^antmaze-(?P<task>umaze|umaze-diverse|medium-play|medium-diverse|large-play"
        r"|large-diverse)$",
        # D4RL's procedure and file layout, made here; r - 1 and gamma 0.997 as the paper
        {"origin": "generated", "generator": "d4rl_antmaze", "score": "d4rl"},
        _d4rl_procedure_antmaze,
    ),
    Family(
        r"^maze2d-(?P<maze>umaze|medium|large)(?P<dense>-dense)?$",
        {"origin": "generated", "generator": "maze2d", "gamma": 0.99, "score": "d4rl"},
        _maze2d,
    ),
    Family(
        r"^(?P<env>hopper|halfcheetah|walker2d)-random$",
        {
            "origin": "generated",
            "generator": "locomotion",
            "gamma": 1.0,
            "score": "d4rl",
            "iql_rewards": "locomotion",
        },
        _locomotion,
    ),
    Family(
        r"^(?P<env>hopper|halfcheetah|walker2d)-(?P<task>medium|medium-replay|expert"
        r"|medium-expert)$",
        # D4RL's procedure and v2 layout, made here; labels and scores as D4RL's files
        {"origin": "generated", "score": "d4rl", "iql_rewards": "locomotion"},
        _gym_procedure,
    ),
    Family(
        r"^antmaze-(?P<task>umaze|umaze-diverse|medium-play|medium-diverse|large-play"
        r"|large-diverse)-(?P<version>v[0-2])$",
        {"origin": "d4rl", "description": "D4RL dataset read from disk", "score": "d4rl"},
        _d4rl_antmaze,
    ),
    Family(
        r"^maze2d-(?P<maze>umaze|medium|large)(?P<dense>-dense)?-v1$",
        {"origin": "d4rl", "description": "D4RL dataset read from disk", "score": "d4rl"},
        _d4rl_maze2d,
    ),
    Family(
        r"^(?P<env>hopper|halfcheetah|walker2d)-"
        r"(?P<task>random|medium|medium-replay|medium-expert|expert)-v2$",
        {"origin": "d4rl", "score": "d4rl", "iql_rewards": "locomotion"},
        _d4rl_gym,
    ),
    Family(
        r"^(point|ant|humanoid)maze-[a-z]+-[a-z]+(-singletask(-task[1-5])?)?-v0(-val)?$",
        {
            "origin": "ogbench",
            "description": "OGBench dataset read from disk",
            "env": None,
            "gamma": 0.997,
        },
        _ogbench,
    ),
)

_FILE_SUFFIXES = (".hdf5", ".h5", ".npz", ".npy", ".json")


def looks_like_path(name: str) -> bool:
    """A name the user meant as a file or folder (not a registry name or a Minari id)."""
    return name.startswith(("/", "./", "../", "~")) or name.lower().endswith(_FILE_SUFFIXES)


def resolve(name: str) -> DatasetSpec:
    """The spec of a dataset name; :class:`SuperbError` for an unknown one."""
    for family in FAMILIES:
        if match := re.match(family.pattern, name):
            groups = {k: v for k, v in match.groupdict().items()}
            fields = {"description": "", "env": None, **family.fields}
            return DatasetSpec(name=name, **(fields | family.derive(groups, name)))
    if "/" in name and not looks_like_path(name):
        return DatasetSpec(name=name, origin="minari", description="Minari dataset", env=None)
    raise SuperbError(f"unknown dataset '{name}' (see `superb data list`)")


def dataset_names() -> list[str]:
    """Every generated name (the file-based families are open-ended)."""
    names = []
    for maze in ("medium", "large", "giant"):
        for kind in ("stitch", "navigate"):
            names += [f"pointmaze-{maze}-{kind}", f"pointmaze-{maze}-{kind}-singletask"]
    for maze in ("medium", "large", "giant"):
        for kind in ("stitch", "navigate"):
            names += [f"antmaze-{maze}-{kind}", f"antmaze-{maze}-{kind}-singletask"]
    names += [f"antmaze-{task}" for task in D4RL_ANTMAZE_TASKS]
    names += [f"maze2d-{m}{d}" for m in ("umaze", "medium", "large") for d in ("", "-dense")]
    for env in ("hopper", "halfcheetah", "walker2d"):
        names += [f"{env}-{task}" for task in GYM_TASKS]
    return names


# ------------------------------------------------------------------------ files
def cache_path(spec: DatasetSpec, size: int, seed: int) -> Path:
    if spec.generator is None:
        raise SuperbError(f"'{spec.name}' is read from disk, not generated here")
    base = spec.base_name or spec.name
    suffix = GENERATORS[spec.generator][1]
    return cache_dir() / "generated" / f"{base}-n{size}-s{seed}{suffix}"


def generate(
    spec: DatasetSpec, size: int | None = None, seed: int = 0, *, progress: bool = True
) -> Path:
    """Generate a dataset into the cache (or reuse it); the cached file's path."""
    from superb.data.raw_arrays import write_raw

    if spec.generator is None:
        raise SuperbError(f"'{spec.name}' is read from disk, not generated here")
    size = spec.default_size if size is None else size
    if size <= 0:
        raise SuperbError(f"size must be a positive number of transitions, got {size}")
    path = cache_path(spec, size, seed)
    if not path.exists():
        function = GENERATORS[spec.generator][0]
        arrays = function(
            **spec.generator_kwargs, num_transitions=size, seed=seed, progress=progress
        )
        write_raw(path, arrays)
    return path
