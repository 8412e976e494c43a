"""The registry: names, caching, and evaluation envs that agree with the datasets' labels."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest

from superb.envs import datasets, make, registry, scoring
from superb.errors import DataError, SuperbError


@pytest.fixture(autouse=True)
def data_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("SUPERB_DATA", str(tmp_path / "data"))
    return tmp_path / "data"


def test_resolve_names() -> None:
    spec = registry.resolve("pointmaze-large-stitch-singletask-task3")
    assert (spec.task, spec.base_name, spec.score) == (3, "pointmaze-large-stitch", "success")
    assert spec.env is not None and spec.env.env_id == "pointmaze-large-singletask-task3-v0"
    assert registry.resolve("pointmaze-medium-navigate").env is None  # goal-conditioned
    hopper = registry.resolve("hopper-random")
    assert hopper.ref_scores == (-20.272305, 3234.3) and hopper.score == "d4rl"
    assert scoring.normalized_score(hopper, 3234.3, 0.0) == pytest.approx(100.0)
    antmaze = registry.resolve("antmaze-medium-diverse-v2")
    assert (antmaze.reward_transform, antmaze.gamma, antmaze.origin) == ("antmaze", 0.997, "d4rl")
    made = registry.resolve("antmaze-medium-diverse")  # D4RL's procedure, made here
    assert (made.origin, made.generator, made.generator_kwargs) == (
        "generated",
        "d4rl_antmaze",
        {"task": "medium-diverse"},
    )
    assert (made.reward_transform, made.gamma, made.score) == ("antmaze", 0.997, "d4rl")
    assert made.env == antmaze.env  # evaluated exactly as the user's D4RL file
    assert registry.cache_path(made, 1000, 0).name == "antmaze-medium-diverse-n1000-s0.hdf5"
    with pytest.raises(SuperbError, match="unknown dataset 'pointmaze-tiny-stitch'"):
        registry.resolve("pointmaze-tiny-stitch")
    names = registry.dataset_names()
    for name in names:
        assert registry.resolve(name).name == name
    for env in ("hopper", "halfcheetah", "walker2d"):  # every D4RL Gym name made here
        for task in ("random", "medium", "medium-replay", "expert", "medium-expert"):
            assert f"{env}-{task}" in names


def test_cache_is_reused(data_home: Path) -> None:
    spec = registry.resolve("pointmaze-medium-stitch")
    path = datasets.generate(spec, 400, 3, progress=False)
    assert path == data_home / "generated" / "pointmaze-medium-stitch-n400-s3.npz"
    stamp = path.stat().st_mtime_ns
    assert datasets.generate(spec, 400, 3, progress=False) == path
    assert path.stat().st_mtime_ns == stamp
    single, _ = datasets.load("pointmaze-medium-stitch-singletask", size=400, seed=3)
    assert path.stat().st_mtime_ns == stamp  # the single-task variant relabels the same file
    assert single.metadata["task_goal_xy"] == [20.0, 20.0]


def test_missing_user_file_is_a_clear_error(
    tmp_path: Path, data_home: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    monkeypatch.delenv("D4RL_DATASET_DIR", raising=False)
    with pytest.raises(DataError) as info:
        datasets.load("antmaze-umaze-v2")
    ours = data_home / "d4rl" / "antmaze-umaze-v2.hdf5"
    theirs = (
        tmp_path
        / "home"
        / ".d4rl"
        / "datasets"
        / "Ant_maze_u-maze_noisy_multistart_False_multigoal_False_sparse_fixed.hdf5"
    )
    assert str(info.value).startswith(f"antmaze-umaze-v2: field 'file': not found at {ours} ")
    assert f" nor at {theirs} " in str(info.value)
    # the OGBench names: one place, said the same way
    with pytest.raises(DataError, match=r"not found at .*/\.ogbench/data/pointmaze-medium-stitch"):
        datasets.load("pointmaze-medium-stitch-v0")


def test_pointmaze_env_success_matches_labels() -> None:
    """Every state labelled a success (reward 0) is a success in the evaluation env."""
    data, spec = datasets.load("pointmaze-medium-stitch-singletask", size=20_000, progress=False)
    success = data.rewards == 0
    assert 10 < success.sum() < data.num_steps  # both kinds present
    env = make.make_env(spec)
    env.reset(seed=0)
    unwrapped = env.unwrapped
    # the maze XML OGBench writes to the temp folder is not left behind
    assert Path(unwrapped.fullpath).parent == Path(tempfile.gettempdir())
    assert not Path(unwrapped.fullpath).exists()
    rng = np.random.default_rng(0)
    steps = np.concatenate([np.flatnonzero(success), rng.choice(np.flatnonzero(~success), 300)])
    for t in steps:
        unwrapped.set_xy(data.extras["qpos"][t])
        assert unwrapped.compute_success() == bool(success[t]), t
    # and the env's step reports it the same way, with reward success - 1
    unwrapped.set_xy(data.extras["qpos"][np.flatnonzero(success)[0]])
    _, reward, terminated, _, info = env.step(np.zeros(2, np.float32))
    assert info["success"] == 1.0 and reward == 0.0 and terminated
    env.close()


def test_maze2d_env_rewards_match_labels() -> None:
    data, spec = datasets.load("maze2d-umaze", size=3_000, progress=False)
    env = make.make_env(spec)
    obs, _ = env.reset(seed=0)
    assert obs.shape == data.observations.shape[1:]
    unwrapped = env.unwrapped
    # nor the one Gymnasium-Robotics writes
    assert Path(unwrapped.tmp_xml_file_path).parent == Path(tempfile.gettempdir())
    assert not Path(unwrapped.tmp_xml_file_path).exists()
    goal = np.asarray(unwrapped.goal)
    next_xy = data.extras["infos/qpos"][1:, :2]
    # the data's sparse reward is the env's own rule against the env's fixed evaluation goal
    expected = (np.linalg.norm(next_xy - goal, axis=1) <= 0.45).astype(np.float64)
    np.testing.assert_array_equal(data.rewards[:-1], expected)
    assert data.rewards.sum() > 0
    _, _, _, _, info = env.step(np.zeros(2, np.float32))
    assert "goal_distance" in info and "success" in info
    env.close()


def test_locomotion_env_steps() -> None:
    data, spec = datasets.load("hopper-random", size=500, progress=False)
    env = make.make_env(spec)
    obs, _ = env.reset(seed=0)
    assert obs.shape == data.observations.shape[1:]
    x_before = float(env.unwrapped.data.qpos[0])
    _, reward, *_ = env.step(np.zeros(data.actions.shape[1], np.float32))
    # Hopper's reward with a zero action: forward velocity (x displacement / dt) + 1 for
    # being healthy, no control cost
    velocity = (float(env.unwrapped.data.qpos[0]) - x_before) / env.unwrapped.dt
    assert reward == pytest.approx(velocity + 1.0, abs=1e-9)
    env.close()


def test_vector_env_steps_all_copies() -> None:
    spec = registry.resolve("pointmaze-medium-stitch-singletask")
    envs = make.make_vector_env(spec, 3)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (3, 2)
    _, rewards, _, _, info = envs.step(np.zeros((3, 2), np.float32))
    np.testing.assert_array_equal(rewards, [-1.0, -1.0, -1.0])  # far from the goal
    assert info["success"].shape == (3,)
    envs.close()


def test_iql_reward_scaling_is_named_for_gym_locomotion_only() -> None:
    for name in ("hopper-random", "walker2d-medium-replay-v2", "halfcheetah-expert-v2"):
        assert registry.resolve(name).iql_rewards == "locomotion", name
    for name in ("antmaze-large-diverse-v2", "maze2d-umaze", "pointmaze-medium-stitch-singletask"):
        assert registry.resolve(name).iql_rewards == "same", name


def test_iql_column_scales_locomotion_rewards() -> None:
    from superb.pipeline.stages import iql_rewards

    data, spec = datasets.load("hopper-random", size=300, progress=False)
    setup = type("Setup", (), {"rewards": np.asarray(data.rewards)})()
    ctx = type("Ctx", (), {"spec": spec, "setup": setup, "data": data})()
    rewards = np.asarray(data.rewards, dtype=np.float64)
    returns = [
        rewards[lo:hi].sum()
        for lo, hi in zip(data.episode_starts[:-1], data.episode_starts[1:], strict=True)
    ]
    np.testing.assert_allclose(iql_rewards(ctx), rewards * 1000.0 / (max(returns) - min(returns)))
    # CQL keeps Gym's rewards as they are (CORL's Gym CQL: normalize_reward false)
    from superb.pipeline.config import get_preset
    from superb.pipeline.stages import cql_rewards

    ctx.config = get_preset("quick-gym")
    np.testing.assert_array_equal(cql_rewards(ctx), data.rewards)


def test_dense_maze2d_has_its_own_reference_scores() -> None:
    """D4RL's dense maze2d-v1 references (d4rl/pointmaze/__init__.py), not the sparse ones."""
    expected = {
        "umaze": (68.537689, 193.66285642381482),
        "medium": (44.264742, 297.4552547777125),
        "large": (30.569041, 303.4857382709002),
    }
    for maze, refs in expected.items():
        assert registry.resolve(f"maze2d-{maze}-dense").ref_scores == refs
        assert registry.resolve(f"maze2d-{maze}-dense-v1").ref_scores == refs
    assert registry.resolve("maze2d-umaze").ref_scores == (23.85, 161.86)
    assert registry.resolve("maze2d-umaze-v1").ref_scores == (23.85, 161.86)
