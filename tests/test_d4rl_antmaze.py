"""D4RL AntMaze v2 evaluation on OGBench's ant (superb.envs.d4rl_antmaze).

The D4RL facts below are transcribed from D4RL's sources (github Farama-Foundation/D4RL,
master): the maps from ``d4rl/locomotion/maze_env.py``, the ant from
``d4rl/locomotion/assets/ant.xml``, the protocol from ``ant.py``, ``goal_reaching_env.py``,
``wrappers.py`` (NormalizedBoxEnv) and ``__init__.py`` (antmaze-*-v2). They are independent
data: the checks compare the env with them, never with the module's own constants alone.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("ogbench", reason="ogbench is not installed")

import gymnasium
import mujoco

from superb.data.generators.maze_env import discard_maze_xml
from superb.envs.d4rl_antmaze import (
    D4RL_EPISODE_STEPS,
    D4RL_EVAL_GOALS,
    D4RL_MAZES,
    D4RL_START_XY,
    GOAL_RADIUS,
    make_d4rl_antmaze_env,
    maze_walls,
)
from superb.errors import SuperbError

R, G = "r", "g"  # D4RL's RESET and GOAL marks

# d4rl/locomotion/maze_env.py: the maps of the data sets...
BIG_MAZE = [
    [1, 1, 1, 1, 1, 1, 1, 1],
    [1, R, 0, 1, 1, 0, 0, 1],
    [1, 0, 0, 1, 0, 0, G, 1],
    [1, 1, 0, 0, 0, 1, 1, 1],
    [1, 0, 0, 1, 0, 0, 0, 1],
    [1, G, 1, 0, 0, 1, 0, 1],
    [1, 0, 0, 0, 1, G, 0, 1],
    [1, 1, 1, 1, 1, 1, 1, 1],
]
HARDEST_MAZE = [
    [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1],
    [1, R, 0, 0, 0, 1, G, 0, 0, 0, 0, 1],
    [1, 0, 1, 1, 0, 1, 0, 1, 0, 1, 0, 1],
    [1, 0, 0, 0, 0, G, 0, 1, 0, 0, G, 1],
    [1, 0, 1, 1, 1, 1, 0, 1, 1, 1, 0, 1],
    [1, 0, G, 1, 0, 1, 0, 0, 0, 0, 0, 1],
    [1, 1, 0, 1, 0, 1, 0, 1, 0, 1, 1, 1],
    [1, 0, 0, 1, G, 0, G, 1, 0, G, 0, 1],
    [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1],
]
# ...and those of the antmaze-*-v2 evaluation envs (one goal cell each).
U_MAZE_TEST = [
    [1, 1, 1, 1, 1],
    [1, R, 0, 0, 1],
    [1, 1, 1, 0, 1],
    [1, G, 0, 0, 1],
    [1, 1, 1, 1, 1],
]
BIG_MAZE_TEST = [
    [1, 1, 1, 1, 1, 1, 1, 1],
    [1, R, 0, 1, 1, 0, 0, 1],
    [1, 0, 0, 1, 0, 0, 0, 1],
    [1, 1, 0, 0, 0, 1, 1, 1],
    [1, 0, 0, 1, 0, 0, 0, 1],
    [1, 0, 1, 0, 0, 1, 0, 1],
    [1, 0, 0, 0, 1, 0, G, 1],
    [1, 1, 1, 1, 1, 1, 1, 1],
]
HARDEST_MAZE_TEST = [
    [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1],
    [1, R, 0, 0, 0, 1, 0, 0, 0, 0, 0, 1],
    [1, 0, 1, 1, 0, 1, 0, 1, 0, 1, 0, 1],
    [1, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1],
    [1, 0, 1, 1, 1, 1, 0, 1, 1, 1, 0, 1],
    [1, 0, 0, 1, 0, 1, 0, 0, 0, 0, 0, 1],
    [1, 1, 0, 1, 0, 1, 0, 1, 0, 1, 1, 1],
    [1, 0, 0, 1, 0, 0, 0, 1, 0, G, 0, 1],
    [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1],
]
EVAL_MAPS = {"umaze": U_MAZE_TEST, "medium": BIG_MAZE_TEST, "large": HARDEST_MAZE_TEST}
SCALING = 4.0  # 'maze_size_scaling': 4.0 in every antmaze registration
EPISODE_STEPS = {"umaze": 700, "medium": 1000, "large": 1000}  # max_episode_steps

# D4RL's motors (d4rl/locomotion/assets/ant.xml): gear 1, ctrlrange +-30, in this joint order,
# behind NormalizedBoxEnv (an action a in [-1, 1] becomes 30 a, clipped).
D4RL_CTRLRANGE = (-30.0, 30.0)
D4RL_MOTOR_ORDER = ["hip_4", "ankle_4", "hip_1", "ankle_1", "hip_2", "ankle_2", "hip_3", "ankle_3"]


def d4rl_convention_ant_xml() -> str:
    """OGBench's installed ant.xml with its motors rewritten to D4RL's convention (gear 1,
    ctrlrange +-30). D4RL's own file is not copied into this repository; that its ant is the
    same body was checked once against it (the same actions gave the same trajectory to 1e-7,
    2026-12-15). The model built from this tests our walls, start and action mapping."""
    import ogbench

    root = ET.parse(Path(ogbench.__file__).parent / "locomaze" / "assets" / "ant.xml").getroot()
    for motor in root.iter("motor"):
        motor.set("gear", "1")
        motor.set("ctrlrange", f"{D4RL_CTRLRANGE[0]} {D4RL_CTRLRANGE[1]}")
    return ET.tostring(root, encoding="unicode")


def walls_of(d4rl_map: list[list]) -> np.ndarray:
    """MazeEnv.__init__: a block where the struct is 1 (r and g cells are free)."""
    return np.array([[1 if c == 1 else 0 for c in row] for row in d4rl_map])


def d4rl_torso(d4rl_map: list[list]) -> tuple[float, float]:
    """MazeEnv._find_robot: (j, i) of the r cell times the scaling."""
    (ij,) = [(i, j) for i, row in enumerate(d4rl_map) for j, c in enumerate(row) if c == R]
    return ij[1] * SCALING, ij[0] * SCALING


def d4rl_cell_xy(d4rl_map: list[list], ij: tuple[int, int]) -> tuple[float, float]:
    """MazeEnv._rowcol_to_xy without noise: (col * s - torso_x, row * s - torso_y)."""
    torso_x, torso_y = d4rl_torso(d4rl_map)
    return ij[1] * SCALING - torso_x, ij[0] * SCALING - torso_y


def goal_cell(d4rl_map: list[list]) -> tuple[int, int]:
    (ij,) = [(i, j) for i, row in enumerate(d4rl_map) for j, c in enumerate(row) if c == G]
    return ij


@pytest.fixture(scope="module")
def envs():
    made = {maze: make_d4rl_antmaze_env(maze, seed=0) for maze in EVAL_MAPS}
    yield made
    for env in made.values():
        env.close()


def settled_state(env, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """The ant's qpos after 20 zero-action steps from a reset (resting on its legs)."""
    env.reset(seed=seed)
    for _ in range(20):
        env.step(np.zeros(8))
    return env.unwrapped.data.qpos.copy(), env.unwrapped.data.qvel.copy()


# (1) the layouts


@pytest.mark.parametrize(
    ("env_id", "d4rl_map", "d4rl_eval_map"),
    [
        ("antmaze-medium-v0", BIG_MAZE, BIG_MAZE_TEST),
        ("antmaze-large-v0", HARDEST_MAZE, HARDEST_MAZE_TEST),
    ],
)
def test_ogbench_maps_are_d4rl_big_and_hardest_maze(env_id, d4rl_map, d4rl_eval_map) -> None:
    import ogbench  # noqa: F401

    env = discard_maze_xml(gymnasium.make(env_id))
    try:
        ogbench_map = np.asarray(env.unwrapped.maze_map)
        assert ogbench_map.shape == walls_of(d4rl_map).shape
        for i, (ours, theirs) in enumerate(zip(ogbench_map, walls_of(d4rl_map), strict=True)):
            assert ours.tolist() == theirs.tolist(), f"row {i}"
        # The evaluation map has the same walls (only its goal marks differ).
        np.testing.assert_array_equal(walls_of(d4rl_eval_map), walls_of(d4rl_map))
        # OGBench's cell (i, j) is at (4 j - 4, 4 i - 4): D4RL's with its torso offset.
        for ij in [(1, 1), (2, 3), (6, 6)]:
            assert env.unwrapped.ij_to_xy(ij) == d4rl_cell_xy(d4rl_map, ij)
    finally:
        env.close()


@pytest.mark.parametrize("maze", list(EVAL_MAPS))
def test_env_walls_are_d4rl_eval_layout(envs, maze) -> None:
    d4rl_map = EVAL_MAPS[maze]
    assert D4RL_MAZES[maze] == tuple("".join(str(c) for c in row) for row in d4rl_map)
    np.testing.assert_array_equal(maze_walls(maze), walls_of(d4rl_map))
    model = envs[maze].unwrapped.model
    torso_x, torso_y = d4rl_torso(d4rl_map)
    blocks = {}
    for g in range(model.ngeom):
        name = model.geom(g).name
        if name.startswith("block_"):
            i, j = map(int, name.split("_")[1:])
            blocks[(i, j)] = (model.geom_pos[g].copy(), model.geom_size[g].copy())
    expected = {(i, j) for i, row in enumerate(d4rl_map) for j, c in enumerate(row) if c == 1}
    assert set(blocks) == expected
    for (i, j), (pos, size) in blocks.items():
        # MazeEnv.__init__'s block: pos (j s - torso_x, i s - torso_y, h/2 s), size (s/2, s/2,
        # h/2 s) with maze_height 0.5.
        np.testing.assert_allclose(pos, [j * SCALING - torso_x, i * SCALING - torso_y, 1.0])
        np.testing.assert_allclose(size, [2.0, 2.0, 1.0])
    (r_cell,) = [(i, j) for i, row in enumerate(d4rl_map) for j, c in enumerate(row) if c == R]
    assert D4RL_START_XY == d4rl_cell_xy(d4rl_map, r_cell) == (0.0, 0.0)
    assert D4RL_EVAL_GOALS[maze] == d4rl_cell_xy(d4rl_map, goal_cell(d4rl_map))
    assert D4RL_EVAL_GOALS == {"umaze": (0.0, 8.0), "medium": (20.0, 20.0), "large": (32.0, 24.0)}


# (2) the observation


def test_observation_is_d4rl_qpos15_qvel14(envs) -> None:
    env = envs["medium"]
    model = env.unwrapped.model
    # D4RL's qpos layout: the free joint (x, y, z, quaternion), then the legs in body order.
    names = [model.joint(k).name for k in range(model.njnt)]
    assert names == ["root"] + [f"{p}_{n}" for n in (1, 2, 3, 4) for p in ("hip", "ankle")]
    assert list(model.jnt_qposadr) == [0, *range(7, 15)]
    assert (model.nq, model.nv) == (15, 14)
    assert env.observation_space.shape == (29,)

    rng = np.random.default_rng(7)
    low, high = model.jnt_range[1:, 0], model.jnt_range[1:, 1]
    for _ in range(5):
        quat = rng.normal(size=4)
        qpos = np.concatenate(
            [
                [rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5), rng.uniform(0.4, 0.9)],
                quat / np.linalg.norm(quat),
                rng.uniform(low, high),
            ]
        )
        qvel = rng.normal(size=14)
        env.reset(seed=0)
        env.unwrapped.set_state(qpos, qvel)
        obs = env.current_observation()
        assert obs.dtype == np.float64
        np.testing.assert_array_equal(obs, np.concatenate([qpos[:15], qvel[:14]]))
    obs, *_ = env.step(rng.uniform(-1, 1, 8))
    data = env.unwrapped.data
    assert obs.dtype == np.float64 and obs.shape == (29,)
    np.testing.assert_array_equal(obs, np.concatenate([data.qpos[:15], data.qvel[:14]]))
    obs, _ = env.reset(seed=1)
    np.testing.assert_array_equal(obs, np.concatenate([data.qpos[:15], data.qvel[:14]]))


# (3) the start


@pytest.mark.parametrize("maze", ["umaze", "large"])
def test_start_is_d4rl_reset_with_its_noise(envs, maze) -> None:
    env = envs[maze]
    init_qpos = np.array([0, 0, 0.75, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0], dtype=float)
    np.testing.assert_array_equal(env.unwrapped.init_qpos, init_qpos)  # the XML's qpos0
    global_state = np.random.get_state()
    n = 500
    qpos = np.empty((n, 15))
    qvel = np.empty((n, 14))
    for s in range(n):
        obs, _ = env.reset(seed=s)
        qpos[s], qvel[s] = obs[:15], obs[15:]
    assert np.array_equal(np.random.get_state()[1], global_state[1])  # never np.random
    # AntEnv.reset_model: init_qpos + U(-0.1, 0.1) on every qpos, 0.1 N(0, 1) on every qvel.
    noise = qpos - init_qpos
    assert np.all(np.abs(noise) <= 0.1) and np.all(np.abs(noise).max(axis=0) > 0.09)
    np.testing.assert_allclose(noise.mean(axis=0), 0.0, atol=0.015)
    np.testing.assert_allclose(noise.std(axis=0), 0.1 / np.sqrt(3), rtol=0.1)
    np.testing.assert_allclose(qvel.mean(axis=0), 0.0, atol=0.025)
    np.testing.assert_allclose(qvel.std(axis=0), 0.1, rtol=0.12)
    np.testing.assert_allclose(qpos[:, :2].mean(axis=0), D4RL_START_XY, atol=0.015)


# (4) the goal and the success radius


@pytest.mark.parametrize("maze", list(EVAL_MAPS))
def test_goal_is_d4rl_eval_goal_with_its_noise(envs, maze) -> None:
    env = envs[maze]
    d4rl_map = EVAL_MAPS[maze]
    cell_xy = np.array(d4rl_cell_xy(d4rl_map, goal_cell(d4rl_map)))
    goals = []
    for s in range(400):
        _, info = env.reset(seed=s)
        goals.append(info["goal"])
        np.testing.assert_array_equal(env.unwrapped.cur_goal_xy, info["goal"])
        np.testing.assert_array_equal(env.goal, info["goal"])
    goals = np.array(goals)
    # goal_sampler: _rowcol_to_xy(add_random_noise=True) adds U(0, s/4) = U(0, 1), then
    # U(0, 0.5) * s/4 = U(0, 0.5), then max(., 0): in [cell, cell + 1.5], mean cell + 0.75.
    offset = goals - cell_xy
    assert np.all(offset >= 0.0) and np.all(offset <= 1.5)
    np.testing.assert_allclose(offset.mean(axis=0), 0.75, atol=0.06)
    np.testing.assert_allclose(offset.std(axis=0), np.sqrt(1 / 12 + 0.25 / 12), rtol=0.1)
    assert np.unique(goals[:, 0]).size == goals.shape[0]  # a new goal every reset (v2_resets)


@pytest.mark.parametrize("maze", ["umaze", "medium"])
def test_success_within_half_a_unit_of_the_goal(envs, maze) -> None:
    env = envs[maze]
    qpos, _ = settled_state(env)
    goal = env.goal
    for offset, success in [(0.0, True), (0.4, True), (0.6, False), (1.0, False)]:
        direction = np.array([np.cos(1.0), np.sin(1.0)])
        state = qpos.copy()
        state[:2] = goal + offset * direction
        env.unwrapped.set_state(state, np.zeros(14))
        assert env.goal_distance() == pytest.approx(offset, abs=1e-9)
        _, reward, terminated, truncated, info = env.step(np.zeros(8))
        assert info["success"] is success, offset
        assert terminated is success and not truncated
        assert reward == (1.0 if success else 0.0)
        assert info["goal_distance"] == pytest.approx(offset, abs=0.01)
        assert (info["goal_distance"] <= GOAL_RADIUS) is success
    assert GOAL_RADIUS == 0.5


# (5) the episode length


@pytest.mark.parametrize("maze", list(EVAL_MAPS))
def test_episode_lengths_are_d4rl(envs, maze) -> None:
    env = envs[maze]
    assert env.max_episode_steps == EPISODE_STEPS[maze] == D4RL_EPISODE_STEPS[maze]
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, terminated, truncated, _ = env.step(np.zeros(8))
        steps += 1
        assert not terminated
        if truncated:
            break
    assert steps == EPISODE_STEPS[maze]
    env.reset(seed=1)  # a reset starts the count again
    assert not any(env.step(np.zeros(8))[3] for _ in range(EPISODE_STEPS[maze] - 1))
    assert env.step(np.zeros(8))[3]


def test_max_episode_steps_override_and_bad_arguments() -> None:
    env = make_d4rl_antmaze_env("umaze", max_episode_steps=3)
    env.reset(seed=0)
    assert [env.step(np.zeros(8))[3] for _ in range(3)] == [False, False, True]
    with pytest.raises(SuperbError, match="call reset"):
        make_d4rl_antmaze_env("umaze").step(np.zeros(8))
    with pytest.raises(SuperbError, match=r"shape \(8,\)"):
        env.step(np.zeros(7))
    env.close()
    with pytest.raises(SuperbError, match="unknown D4RL ant maze"):
        make_d4rl_antmaze_env("giant")
    for bad in (0, -5, 2.5, True):
        with pytest.raises(SuperbError, match="max_episode_steps"):
            make_d4rl_antmaze_env("umaze", max_episode_steps=bad)


# (6) seeding


def rollout(env, seed: int | None, steps: int = 60) -> np.ndarray:
    actions = np.random.default_rng(123).uniform(-1, 1, size=(steps, 8))
    obs, _ = env.reset(seed=seed)
    observations = [obs]
    for a in actions:
        observations.append(env.step(a)[0])
    return np.array(observations)


def test_same_seed_same_trajectory_other_seed_another() -> None:
    first, second = make_d4rl_antmaze_env("medium"), make_d4rl_antmaze_env("medium")
    try:
        a = rollout(first, seed=5)
        b = rollout(second, seed=5)
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(rollout(first, seed=5), a)  # the same env, reset again
        c = rollout(second, seed=6)
        assert not np.allclose(a[0], c[0])
        assert np.abs(a.mean(axis=0) - c.mean(axis=0)).max() > 1e-3
        assert np.linalg.norm(a[-1, :2] - c[-1, :2]) > 1e-3
        # The construction seed seeds the first reset that passes none.
        d = rollout(make_d4rl_antmaze_env("medium", seed=5), seed=None)
        np.testing.assert_array_equal(d, a)
    finally:
        first.close()
        second.close()


# (7) the control step and the actuators


def test_control_step_and_actuators_are_d4rl(envs) -> None:
    env = envs["umaze"]
    unwrapped = env.unwrapped
    model = unwrapped.model
    # D4RL's ant.xml: timestep 0.02, RK4, MujocoEnv(file_path, 5): dt = 0.02 x 5.
    assert unwrapped.frame_skip == 5
    assert model.opt.timestep == 0.02
    assert unwrapped.dt == pytest.approx(0.1)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    # Motors on the same joints in the same order.
    names = [model.joint(model.actuator_trnid[k, 0]).name for k in range(model.nu)]
    assert names == D4RL_MOTOR_ORDER
    # D4RL: gear 1, ctrlrange ±30 behind NormalizedBoxEnv (a in [-1, 1] -> 30 a); the torque
    # range gear x ctrlrange is ±30 in both, and the policy's action box is [-1, 1] in both.
    np.testing.assert_allclose(
        model.actuator_gear[:, :1] * model.actuator_ctrlrange, [list(D4RL_CTRLRANGE)] * 8
    )
    np.testing.assert_array_equal(env.action_space.low, -1.0)
    np.testing.assert_array_equal(env.action_space.high, 1.0)
    # The torque an action gives: 30 clip(a, -1, 1) (NormalizedBoxEnv scales, then clips).
    action = np.array([-1.7, -1.0, -0.3, 0.0, 0.2, 0.9, 1.0, 2.5])
    env.reset(seed=0)
    env.step(action)
    mujoco.mj_forward(model, unwrapped.data)
    lb, ub = D4RL_CTRLRANGE
    d4rl_ctrl = np.clip(lb + (action + 1.0) * 0.5 * (ub - lb), lb, ub)
    dofs = model.jnt_dofadr[model.actuator_trnid[:, 0]]  # the joint torques (gear x force)
    np.testing.assert_allclose(unwrapped.data.qfrc_actuator[dofs], d4rl_ctrl * 1.0)


def d4rl_maze_model(d4rl_map: list[list]) -> mujoco.MjModel:
    """The D4RL-convention ant with MazeEnv.__init__'s blocks added, compiled by this MuJoCo."""
    root = ET.fromstring(d4rl_convention_ant_xml())
    worldbody = root.find(".//worldbody")
    torso_x, torso_y = d4rl_torso(d4rl_map)
    for i, row in enumerate(d4rl_map):
        for j, struct in enumerate(row):
            if struct == 1:
                ET.SubElement(
                    worldbody,
                    "geom",
                    name=f"block_{i}_{j}",
                    pos=f"{j * SCALING - torso_x} {i * SCALING - torso_y} {0.5 / 2 * SCALING}",
                    size=f"{0.5 * SCALING} {0.5 * SCALING} {0.5 / 2 * SCALING}",
                    type="box",
                    material="",
                    contype="1",
                    conaffinity="1",
                    rgba="0.7 0.5 0.3 1.0",
                )
    return mujoco.MjModel.from_xml_string(ET.tostring(root, encoding="unicode"))


def test_dynamics_equal_d4rl_ant_maze_model(envs) -> None:
    """The same start and actions in a model built the way D4RL builds its maze (its motor
    convention and action mapping, its wall formula) give the same trajectory, against a wall
    too."""
    env = envs["umaze"]
    unwrapped = env.unwrapped
    d4rl = d4rl_maze_model(U_MAZE_TEST)
    assert [d4rl.joint(k).name for k in range(d4rl.njnt)] == [
        unwrapped.model.joint(k).name for k in range(unwrapped.model.njnt)
    ]
    np.testing.assert_allclose(unwrapped.model.body_mass, d4rl.body_mass)
    data = mujoco.MjData(d4rl)
    lb, ub = D4RL_CTRLRANGE
    rng = np.random.default_rng(0)
    touched = set()
    for start_xy in [(0.0, 0.0), (0.0, 1.3)]:  # in the open; pressed against block_2_1
        qpos, _ = settled_state(env)
        qpos[:2] = start_xy
        unwrapped.set_state(qpos, np.zeros(14))
        mujoco.mj_resetData(d4rl, data)
        data.qpos[:], data.qvel[:] = qpos, 0.0
        mujoco.mj_forward(d4rl, data)
        for _ in range(150):
            action = rng.uniform(-1.2, 1.2, 8)
            obs, *_ = env.step(action)
            data.ctrl[:] = np.clip(lb + (action + 1.0) * 0.5 * (ub - lb), lb, ub)
            mujoco.mj_step(d4rl, data, nstep=5)
            for c in data.contact[: data.ncon]:
                touched |= {d4rl.geom(c.geom1).name, d4rl.geom(c.geom2).name}
        d4rl_obs = np.concatenate([data.qpos[:15], data.qvel[:14]])
        np.testing.assert_allclose(obs, d4rl_obs, atol=1e-7)
    assert "block_2_1" in touched


# the env's files and the evaluator


def test_no_maze_xml_left_in_tmp() -> None:
    env = make_d4rl_antmaze_env("umaze")
    assert not os.path.exists(env.unwrapped.fullpath)
    env.close()


def test_evaluator_reads_success_and_distance() -> None:
    from superb.envs.evaluate import NO_TARGETS, evaluate_policy

    def make_env(seed: int):
        return make_d4rl_antmaze_env("umaze", seed=seed, max_episode_steps=4)

    results = evaluate_policy(
        lambda obs, goal: np.zeros((obs.shape[0], 8)), NO_TARGETS, make_env, 2, seed=3
    )
    np.testing.assert_array_equal(results.lengths, [4, 4])
    assert not results.successes.any() and np.all(results.returns == 0.0)
    assert np.all(results.final_distances > 7.0)  # the goal is 8 units away, past the U's arm
