"""Tests for the local dataset generators, each checked against an independent computation.

The references are the simulators' own code (OGBench's ``get_oracle_subgoal`` and its BFS map,
the env's physics replayed step by step), a separate tabular Q-iteration for D4RL's planner, and
the environments' documented reward and termination rules written out here by hand.
"""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pytest

from superb.data.generators import (
    OracleSubgoal,
    bfs_distances,
    generate_locomotion_random,
    generate_maze2d,
    generate_pointmaze,
    maze2d_goal_xy,
    maze_cells,
)
from superb.data.generators.maze2d import GOAL_CELLS, make_maze2d_env, maze2d_map, plan_cells
from superb.data.generators.pointmaze import episodes_needed, make_pointmaze_env
from superb.errors import SuperbError

POINTMAZES = ("medium", "large", "giant")


# ----------------------------------------------------------------------------- helpers


def _assert_same(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> None:
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def _differs(a: dict[str, np.ndarray], b: dict[str, np.ndarray], key: str) -> bool:
    return a[key].shape != b[key].shape or not np.array_equal(a[key], b[key])


@pytest.fixture(scope="module")
def pointmaze_envs():
    state = np.random.get_state()  # OGBench's reset draws from the global np.random
    envs = {maze: make_pointmaze_env(maze, 201) for maze in POINTMAZES}
    for env in envs.values():
        env.reset(seed=0)
    np.random.set_state(state)
    yield envs
    for env in envs.values():
        env.close()


@pytest.fixture(scope="module")
def stitch() -> dict[str, np.ndarray]:
    return generate_pointmaze("medium", "stitch", 1000, seed=3, progress=False)


@pytest.fixture(scope="module")
def navigate() -> dict[str, np.ndarray]:
    return generate_pointmaze("medium", "navigate", 1000, seed=5, progress=False)


def _episodes(data: dict[str, np.ndarray]) -> list[slice]:
    ends = np.flatnonzero(data["terminals"])
    starts = np.r_[0, ends[:-1] + 1]
    return [slice(s, e + 1) for s, e in zip(starts, ends, strict=True)]


# ----------------------------------------------------------------------------- pointmaze grid


@pytest.mark.parametrize("maze", POINTMAZES)
def test_fast_subgoal_equals_env_oracle(pointmaze_envs, maze: str) -> None:
    env = pointmaze_envs[maze].unwrapped
    oracle = OracleSubgoal(env)
    rng = np.random.default_rng(0)
    all_cells, _ = maze_cells(env.maze_map)
    height, width = env.maze_map.shape
    for _ in range(15):
        gi, gj = all_cells[rng.integers(len(all_cells))]
        goal = np.array(env.ij_to_xy((gi, gj))) + rng.uniform(-1, 1, 2)
        # Positions anywhere over the map, walls and cell borders included.
        xs = rng.uniform(-6.0, (width - 1) * 4.0 - 2.0, 40)
        ys = rng.uniform(-6.0, (height - 1) * 4.0 - 2.0, 40)
        for xy in np.stack([xs, ys], axis=1):
            expected, _ = env.get_oracle_subgoal(xy, goal)
            np.testing.assert_array_equal(oracle(xy, goal), expected)


@pytest.mark.parametrize("maze", POINTMAZES)
def test_bfs_distances_equal_env_bfs_map(pointmaze_envs, maze: str) -> None:
    env = pointmaze_envs[maze].unwrapped
    all_cells, _ = maze_cells(env.maze_map)
    for goal_ij in all_cells[::3]:
        _, env_map = env.get_oracle_subgoal(np.array(env.ij_to_xy(goal_ij)), env.ij_to_xy(goal_ij))
        np.testing.assert_array_equal(bfs_distances(env.maze_map, goal_ij), env_map)


def test_maze_cells_vertices_exclude_straight_hallways(pointmaze_envs) -> None:
    grid = pointmaze_envs["medium"].unwrapped.maze_map
    all_cells, vertex_cells = maze_cells(grid)
    assert set(all_cells) == {(int(i), int(j)) for i, j in np.argwhere(grid == 0)}
    for i, j in all_cells:
        free = [grid[i - 1, j] == 0, grid[i + 1, j] == 0, grid[i, j - 1] == 0, grid[i, j + 1] == 0]
        straight = free in ([True, True, False, False], [False, False, True, True])
        assert ((i, j) in vertex_cells) == (not straight)
    assert (3, 3) not in vertex_cells  # a horizontal hallway cell of the medium maze
    assert (1, 1) in vertex_cells  # a corner


def test_episode_counts_follow_ogbench() -> None:
    assert episodes_needed(1_000_000, 201) == 5000
    assert episodes_needed(1_000_000, 1001) == 1000
    assert episodes_needed(1_000_000, 2001) == 500
    assert episodes_needed(201, 201) == 2


# ----------------------------------------------------------------------------- pointmaze data


def test_stitch_layout(stitch, pointmaze_envs) -> None:
    n = 5 * 201
    assert {k: v.shape for k, v in stitch.items()} == {
        "observations": (n, 2),
        "actions": (n, 2),
        "terminals": (n,),
        "qpos": (n, 2),
        "qvel": (n, 2),
        "goal_xy": (n, 2),
    }
    assert stitch["terminals"].dtype == bool
    assert all(stitch[k].dtype == np.float32 for k in stitch if k != "terminals")
    np.testing.assert_array_equal(np.flatnonzero(stitch["terminals"]), np.arange(200, n, 201))
    # A pointmaze observation is the agent's position: qpos itself.
    np.testing.assert_array_equal(stitch["qpos"][:, :2], stitch["observations"][:, :2])
    assert np.all(np.abs(stitch["actions"]) <= 1.0)
    env = pointmaze_envs["medium"].unwrapped
    for episode in _episodes(stitch):
        goals = stitch["goal_xy"][episode]
        assert np.all(goals == goals[0])
        start_ij = env.xy_to_ij(stitch["observations"][episode][0])
        goal_ij = env.xy_to_ij(goals[0])
        # Distances from the goal by the env's own BFS map, and from the start likewise.
        _, from_goal = env.get_oracle_subgoal(np.array(env.ij_to_xy(goal_ij)), goals[0])
        _, from_start = env.get_oracle_subgoal(
            np.array(env.ij_to_xy(start_ij)), env.ij_to_xy(start_ij)
        )
        if np.any(from_start == 4):
            assert from_goal[start_ij] == 4
        else:
            assert goal_ij == start_ij


def test_noise_free_actions_are_unit_vectors_to_env_oracle(pointmaze_envs) -> None:
    data = generate_pointmaze("large", "stitch", 400, seed=1, progress=False, noise=0.0)
    env = pointmaze_envs["large"].unwrapped
    for t in range(0, len(data["actions"]), 3):
        xy = data["observations"][t].astype(np.float64)
        subgoal, _ = env.get_oracle_subgoal(xy, data["goal_xy"][t].astype(np.float64))
        distance = np.linalg.norm(subgoal - xy)
        # The stored float32 position moves the direction by about 2e-6 / distance.
        np.testing.assert_allclose(
            data["actions"][t], (subgoal - xy) / (distance + 1e-6), atol=1e-5 + 1e-5 / distance
        )


def test_action_noise_is_gaussian_with_std_half(pointmaze_envs) -> None:
    # a = clip(d + e, -1, 1) with d the env oracle's direction and e ~ N(0, 0.5) per coordinate:
    # compare the clipped count and the sum of (a - d)^2 with their expectations under that law.
    data = generate_pointmaze("medium", "stitch", 2000, seed=11, progress=False)
    env = pointmaze_envs["medium"].unwrapped
    directions = []
    for xy, goal in zip(data["observations"], data["goal_xy"], strict=True):
        xy = xy.astype(np.float64)
        subgoal, _ = env.get_oracle_subgoal(xy, goal.astype(np.float64))
        directions.append((subgoal - xy) / (np.linalg.norm(subgoal - xy) + 1e-6))
    d = np.concatenate(directions)
    a = data["actions"].astype(np.float64).ravel()
    nodes, weights = np.polynomial.hermite.hermgauss(120)
    e = 0.5 * math.sqrt(2) * nodes  # Gauss-Hermite nodes for N(0, 0.5^2)
    w = weights / math.sqrt(math.pi)
    phi = np.vectorize(lambda z: 0.5 * (1 + math.erf(z / math.sqrt(2))))
    clipped_p = phi((-1 - d) / 0.5) + 1 - phi((1 - d) / 0.5)
    clipped = np.abs(a) == 1.0
    assert abs(clipped.sum() - clipped_p.sum()) < 5 * math.sqrt(np.sum(clipped_p * (1 - clipped_p)))
    sq = (np.clip(d[:, None] + e, -1, 1) - d[:, None]) ** 2
    mean_sq, var_sq = sq @ w, (sq**2) @ w - (sq @ w) ** 2
    observed = np.sum((a - d) ** 2)
    assert abs(observed - mean_sq.sum()) < 5 * math.sqrt(var_sq.sum())


def test_pointmaze_replay_reproduces_observations(stitch, pointmaze_envs) -> None:
    env = pointmaze_envs["medium"].unwrapped
    for t in range(0, len(stitch["actions"])):
        if stitch["terminals"][t]:
            continue
        env.set_state(stitch["qpos"][t].astype(np.float64), stitch["qvel"][t].astype(np.float64))
        ob, *_ = env.step(stitch["actions"][t].astype(np.float64))
        np.testing.assert_allclose(ob, stitch["observations"][t + 1], atol=1e-4)


def test_navigate_goals_are_vertices_and_renew_on_success(navigate, pointmaze_envs) -> None:
    env = pointmaze_envs["medium"].unwrapped
    _, vertex_cells = maze_cells(env.maze_map)
    assert len(navigate["terminals"]) == 1001
    np.testing.assert_array_equal(np.flatnonzero(navigate["terminals"]), [1000])
    goals, obs = navigate["goal_xy"], navigate["observations"]
    for goal in np.unique(goals, axis=0):
        assert env.xy_to_ij(goal) in vertex_cells
    changes = 0
    for t in range(len(goals) - 1):
        distance = np.linalg.norm(obs[t + 1].astype(np.float64) - goals[t])
        changed = not np.array_equal(goals[t + 1], goals[t])
        if abs(distance - 1.0) > 1e-5:  # float32 storage blurs the exact boundary
            assert changed == (distance <= 1.0), t
        changes += changed
    assert changes >= 1


def test_pointmaze_deterministic_and_seed_sensitive(stitch) -> None:
    _assert_same(stitch, generate_pointmaze("medium", "stitch", 1000, seed=3, progress=False))
    other = generate_pointmaze("medium", "stitch", 1000, seed=4, progress=False)
    assert _differs(stitch, other, "observations") and _differs(stitch, other, "actions")
    # More episodes extend fewer: the first episodes do not depend on the dataset size.
    short = generate_pointmaze("medium", "stitch", 400, seed=3, progress=False)
    _assert_same(short, {k: v[: 2 * 201] for k, v in stitch.items()})


def test_pointmaze_workers_give_identical_data(stitch) -> None:
    _assert_same(stitch, generate_pointmaze("medium", "stitch", 1000, 3, progress=False, workers=2))


def test_generators_leave_global_numpy_random_alone() -> None:
    np.random.seed(123)
    before = np.random.get_state()
    generate_pointmaze("medium", "navigate", 10, seed=0, progress=False, max_episode_steps=50)
    generate_maze2d("umaze", 50, seed=0, progress=False)
    after = np.random.get_state()
    assert before[0] == after[0] and np.array_equal(before[1], after[1]) and before[2:] == after[2:]


# ----------------------------------------------------------------------------- maze2d


@pytest.fixture(scope="module")
def umaze() -> dict[str, np.ndarray]:
    return generate_maze2d("umaze", 3000, seed=0, progress=False)


_D4RL_MOVES = [(0, 0), (0, -1), (0, 1), (-1, 0), (1, 0)]  # NOOP, UP, DOWN, LEFT, RIGHT


def _successor(grid: np.ndarray, cell, move) -> tuple[int, int]:
    ni, nj = cell[0] + move[0], cell[1] + move[1]
    if 0 <= ni < grid.shape[0] and 0 <= nj < grid.shape[1] and grid[ni, nj] == 0:
        return ni, nj
    return cell[0], cell[1]


def _d4rl_q_values(grid: np.ndarray, target) -> np.ndarray:
    """D4RL's planner written out: 50 sweeps of tabular Q-iteration, γ = 0.99, reward in target."""
    cells = [(i, j) for i in range(grid.shape[0]) for j in range(grid.shape[1])]
    nxt = np.array([[_successor(grid, c, m) for m in _D4RL_MOVES] for c in cells])  # (S, A, 2)
    reward = np.zeros(grid.shape)
    reward[target] = 1.0
    q = np.zeros((*grid.shape, len(_D4RL_MOVES)))
    for _ in range(50):
        v = q.max(axis=2)
        q = (reward.reshape(-1, 1) + 0.99 * v[nxt[..., 0], nxt[..., 1]]).reshape(q.shape)
    return q


def _greedy_path(grid: np.ndarray, q: np.ndarray, start, target) -> list[tuple[int, int]]:
    path, cell = [], (int(start[0]), int(start[1]))
    for _ in range(100):
        cell = _successor(grid, cell, _D4RL_MOVES[int(np.argmax(q[cell]))])
        path.append(cell)
        if cell == tuple(target):
            break
    return path


@pytest.mark.parametrize("maze", ["umaze", "medium", "large"])
def test_planner_equals_d4rl_q_iteration(maze: str) -> None:
    grid = maze2d_map(maze)
    cells = [(int(i), int(j)) for i, j in np.argwhere(grid == 0)]
    for target in cells:
        q = _d4rl_q_values(grid, target)
        for start in cells:
            assert plan_cells(grid, start, target) == _greedy_path(grid, q, start, target)


def test_maze2d_goal_matches_env_geometry() -> None:
    assert np.allclose(maze2d_goal_xy("umaze"), [-1.0, 1.0])
    assert np.allclose(maze2d_goal_xy("medium"), [2.5, -2.5])
    assert np.allclose(maze2d_goal_xy("large"), [3.5, -3.0])
    for maze, cell in GOAL_CELLS.items():
        env = make_maze2d_env(maze)
        assert np.allclose(
            env.unwrapped.maze.cell_rowcol_to_xy(np.array(cell)), maze2d_goal_xy(maze)
        )
        env.close()


def test_maze2d_layout(umaze) -> None:
    n = 3000
    assert {k: v.shape for k, v in umaze.items()} == {
        "observations": (n, 4),
        "actions": (n, 2),
        "rewards": (n,),
        "terminals": (n,),
        "timeouts": (n,),
        "infos/goal": (n, 2),
        "infos/qpos": (n, 2),
        "infos/qvel": (n, 2),
    }
    assert not umaze["terminals"].any() and umaze["timeouts"][-1]
    np.testing.assert_array_equal(umaze["observations"][:, :2], umaze["infos/qpos"])
    np.testing.assert_array_equal(umaze["observations"][:, 2:], umaze["infos/qvel"])
    assert np.all(np.abs(umaze["actions"]) <= 1.0)


def test_maze2d_sparse_reward_is_goal_radius_after_step(umaze) -> None:
    goal = np.array(
        [-1.0, 1.0]
    )  # centre of the umaze G cell (1, 1): x = j + .5 - 2.5, y = 2.5 - i - .5
    distance = np.linalg.norm(umaze["infos/qpos"][1:].astype(np.float64) - goal, axis=1)
    expected = (distance <= 0.45).astype(np.float32)
    mismatch = np.flatnonzero(expected != umaze["rewards"][:-1])
    # float32 storage may flip a step that lies within 1e-5 of the radius.
    assert np.all(np.abs(distance[mismatch] - 0.45) < 1e-5)
    assert umaze["rewards"].sum() > 10


def test_maze2d_dense_reward_and_same_trajectory(umaze) -> None:
    dense = generate_maze2d("umaze", 3000, seed=0, progress=False, reward="dense")
    np.testing.assert_array_equal(dense["observations"], umaze["observations"])
    distance = np.linalg.norm(dense["infos/qpos"][1:].astype(np.float64) - [-1.0, 1.0], axis=1)
    np.testing.assert_allclose(dense["rewards"][:-1], np.exp(-distance), rtol=1e-5, atol=1e-6)


def test_maze2d_targets_renew_after_reaching_or_giving_up(umaze) -> None:
    timeouts, goals, pos = umaze["timeouts"], umaze["infos/goal"], umaze["infos/qpos"]
    ends = np.flatnonzero(timeouts)
    assert len(ends) >= 5
    start = 0
    for end in ends[:-1]:
        segment = goals[start : end + 1]
        assert np.all(segment == segment[0]) and not np.array_equal(goals[end + 1], goals[end])
        # The target's cell centre in env coordinates (umaze 5 x 5): x = j - 2, y = 2 - i.
        i, j = math.floor(2.5 - goals[end][1]), math.floor(goals[end][0] + 2.5)
        centre = np.array([j - 2.0, 2.0 - i])
        reached = np.linalg.norm(pos[end] - centre) < 0.1 + 1e-5
        assert reached or end - start == 300, (start, end)
        start = end + 1


def test_maze2d_replay_reproduces_observations(umaze) -> None:
    env = make_maze2d_env("umaze")
    env.reset(seed=0)
    point = env.unwrapped.point_env
    for t in range(0, len(umaze["actions"]) - 1, 7):
        point.set_state(
            umaze["infos/qpos"][t].astype(np.float64), umaze["infos/qvel"][t].astype(np.float64)
        )
        ob, *_ = point.step(umaze["actions"][t].astype(np.float64))
        np.testing.assert_allclose(ob, umaze["observations"][t + 1], atol=1e-4)
    env.close()


def test_maze2d_deterministic_and_seed_sensitive(umaze) -> None:
    _assert_same(umaze, generate_maze2d("umaze", 3000, seed=0, progress=False))
    other = generate_maze2d("umaze", 3000, seed=1, progress=False)
    assert _differs(umaze, other, "observations") and _differs(umaze, other, "actions")
    noise_free = generate_maze2d("umaze", 3000, seed=0, progress=False, noise=0.0)
    assert _differs(umaze, noise_free, "actions")


# ----------------------------------------------------------------------------- locomotion


def _check_stream(data: dict[str, np.ndarray]) -> list[slice]:
    ends = np.flatnonzero(data["terminals"] | data["timeouts"])
    assert ends[-1] == len(data["terminals"]) - 1
    assert not np.any(data["terminals"] & data["timeouts"])
    starts = np.r_[0, ends[:-1] + 1]
    episodes = [slice(s, e + 1) for s, e in zip(starts, ends, strict=True)]
    for ep in episodes:
        assert ep.stop - ep.start <= 1000
        np.testing.assert_array_equal(
            data["next_observations"][ep][:-1], data["observations"][ep][1:]
        )
    assert np.all(np.abs(data["actions"]) <= 1.0)
    return episodes


def test_hopper_terminals_follow_healthy_rule() -> None:
    data = generate_locomotion_random("hopper", 1500, seed=0, progress=False)
    _check_stream(data)
    nxt = data["next_observations"].astype(np.float64)
    # Hopper-v5: healthy iff z > 0.7, |angle| < 0.2 and every entry of obs[1:] in (-100, 100).
    healthy = (
        (nxt[:, 0] > 0.7) & (np.abs(nxt[:, 1]) < 0.2) & np.all(np.abs(nxt[:, 1:]) < 100, axis=1)
    )
    np.testing.assert_array_equal(data["terminals"], ~healthy)
    assert data["terminals"].sum() > 10


def test_walker_terminals_follow_healthy_rule() -> None:
    data = generate_locomotion_random("walker2d", 1500, seed=0, progress=False)
    _check_stream(data)
    nxt = data["next_observations"].astype(np.float64)
    healthy = (nxt[:, 0] > 0.8) & (nxt[:, 0] < 2.0) & (np.abs(nxt[:, 1]) < 1.0)
    np.testing.assert_array_equal(data["terminals"], ~healthy)


def test_halfcheetah_timeouts_at_1000_and_reward() -> None:
    data = generate_locomotion_random("halfcheetah", 2500, seed=0, progress=False)
    episodes = _check_stream(data)
    assert not data["terminals"].any()
    np.testing.assert_array_equal(np.flatnonzero(data["timeouts"]), [999, 1999, 2499])
    # HalfCheetah-v5: r = (x' - x) / dt - 0.1 |a|^2 with dt = 5 x 0.01.
    x = data["infos/qpos"][:, 0].astype(np.float64)
    a = data["actions"].astype(np.float64)
    for ep in episodes:
        idx = np.arange(ep.start, ep.stop - 1)
        expected = (x[idx + 1] - x[idx]) / 0.05 - 0.1 * np.sum(a[idx] ** 2, axis=1)
        np.testing.assert_allclose(data["rewards"][idx], expected, atol=2e-3)
    assert abs(a.mean()) < 0.05 and abs(a.var() - 1 / 3) < 0.02  # uniform on [-1, 1]


def test_locomotion_deterministic_and_seed_sensitive() -> None:
    a = generate_locomotion_random("hopper", 600, seed=7, progress=False)
    _assert_same(a, generate_locomotion_random("hopper", 600, seed=7, progress=False))
    b = generate_locomotion_random("hopper", 600, seed=8, progress=False)
    assert _differs(a, b, "observations") and _differs(a, b, "actions")


# ----------------------------------------------------------------------------- arguments


@pytest.mark.parametrize(
    "call",
    [
        lambda: generate_pointmaze("tiny", "stitch", 10, 0),
        lambda: generate_pointmaze("medium", "explore", 10, 0),
        lambda: generate_pointmaze("medium", "stitch", 0, 0),
        lambda: generate_pointmaze("medium", "stitch", 2.5, 0),
        lambda: generate_pointmaze("medium", "stitch", True, 0),
        lambda: generate_pointmaze("medium", "stitch", 10, -1),
        lambda: generate_pointmaze("medium", "stitch", 10, 0, noise=-0.1),
        lambda: generate_pointmaze("medium", "stitch", 10, 0, workers=0),
        lambda: generate_maze2d("giant", 10, 0),
        lambda: generate_maze2d("umaze", -5, 0),
        lambda: generate_maze2d("umaze", 10, 0, reward="shaped"),
        lambda: generate_locomotion_random("ant", 10, 0),
        lambda: generate_locomotion_random("hopper", 0, 0),
    ],
)
def test_bad_arguments_raise_one_line_superb_error(call) -> None:
    with pytest.raises(SuperbError) as info:
        call()
    assert "\n" not in str(info.value)


def test_envs_are_the_registered_ones() -> None:
    env = make_pointmaze_env("giant", 2001)
    assert env.spec.id == "pointmaze-giant-v0" and env.spec.max_episode_steps == 2001
    assert env.unwrapped._terminate_at_goal is False
    env.close()
    assert isinstance(gymnasium.spec("Hopper-v5").max_episode_steps, int)
