"""Gym behaviour policies and the D4RL-procedure datasets made from them (issue 15), against
independent oracles: the tanh-Gaussian's closed-form density, D4RL's score formula with its
published reference returns, the simulator itself (stored physics states and actions replay
to the stored next observations), the env's own episode rules, and a run continued from a
checkpoint against the uninterrupted run."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import numpy as np
import pytest
from scipy.stats import norm

from superb.agents.sac import SACConfig, create
from superb.errors import DataError
from tests.conftest import assert_same_leaves, train_killed_between_checkpoints

TINY = SACConfig(hidden=(16,), batch_size=32, learning_rate=3e-4, target_entropy_scale=1.0)


def _policy_file(tmp_path, obs_dim: int, act_dim: int, seed: int = 0):
    from superb.behaviour.medium_expert import save_policy

    path = tmp_path / f"policy-{seed}.msgpack"
    save_policy(path, create(TINY, obs_dim, act_dim, seed), TINY, env="test")
    return path


def test_sampled_log_prob_is_the_tanh_gaussian_density(tmp_path) -> None:
    """log p(a) = log N(atanh a; m, s) - log(1 - a^2), per dimension, summed (scipy)."""
    from superb.data.generators.controller import Controller

    policy = Controller(_policy_file(tmp_path, 11, 3))
    inputs = np.random.default_rng(1).normal(size=(64, 11))
    actions, log_probs = policy.sample_with_log_prob(inputs, np.random.default_rng(2))
    head = policy._head(inputs)
    mean, raw = head[:, :3], head[:, 3:]
    low, high = policy.log_std_min, policy.log_std_max
    log_std = low + np.logaddexp(0.0, (high - np.logaddexp(0.0, high - raw)) - low)
    u = np.arctanh(actions)
    reference = (norm.logpdf(u, mean, np.exp(log_std)) - np.log(1 - actions**2)).sum(axis=1)
    np.testing.assert_allclose(log_probs, reference, rtol=1e-6, atol=1e-6)
    # the same draw as sample()
    np.testing.assert_array_equal(actions, policy.sample(inputs, np.random.default_rng(2)))


def test_d4rl_score_uses_d4rl_reference_returns() -> None:
    from superb.envs.scoring import d4rl_score

    # d4rl/infos.py: REF_MIN_SCORE / REF_MAX_SCORE
    for env, (random, expert) in {
        "hopper": (-20.272305, 3234.3),
        "halfcheetah": (-280.178953, 12135.0),
        "walker2d": (1.629008, 4592.3),
    }.items():
        assert d4rl_score(env, random) == pytest.approx(0.0, abs=1e-9)
        assert d4rl_score(env, expert) == pytest.approx(100.0)
        assert d4rl_score(env, (random + expert) / 2) == pytest.approx(50.0)


def test_gym_task_restores_mid_episode_exactly() -> None:
    from superb.behaviour.medium_expert import GymTask

    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(60, 6))
    a = GymTask("walker2d", seed=3)
    a.reset()
    for action in actions[:25]:
        a.step(action)
    snapshot = json.loads(json.dumps(a.snapshot()))
    after = [a.step(action) for action in actions[25:]]
    b = GymTask("walker2d", seed=99)
    b.restore(snapshot)
    again = [b.step(action) for action in actions[25:]]
    for x, y in zip(after, again, strict=True):
        np.testing.assert_array_equal(x[0], y[0])
        assert x[1:4] == y[1:4]
    # a reset after the restore draws what the original generator would have drawn
    np.testing.assert_array_equal(a.reset(), b.reset())


def test_policy_data_replays_in_the_simulator_and_follows_the_episode_rules(tmp_path) -> None:
    """Hopper (terminates when unhealthy) and HalfCheetah (never terminates): the stored
    physics state plus the stored action, stepped in the env, give the stored next
    observation and reward; episodes end exactly at terminations or at 1000 steps."""
    from superb.data.generators.gym_policy import generate_policy_data
    from superb.data.generators.gym_v2 import make_gym_v2_env

    for env, obs_dim, act_dim, n in (("hopper", 11, 3, 1500), ("halfcheetah", 17, 6, 2300)):
        path = _policy_file(tmp_path, obs_dim, act_dim, seed=len(env))
        data = generate_policy_data(env, "medium", n, seed=4, policy=path, progress=False)
        assert data["observations"].shape == (n, obs_dim)
        assert data["actions"].shape == (n, act_dim)
        assert np.all(np.abs(data["actions"]) <= 1.0)
        ends = np.flatnonzero(data["terminals"] | data["timeouts"])
        assert ends[-1] == n - 1
        lengths = np.diff(np.concatenate([[-1], ends]))
        assert lengths.max() <= 1000
        # a timeout before the data's end is the 1000-step limit; HalfCheetah never
        # terminates, so its 2300 steps are two whole episodes and a cut one
        timed_out = data["timeouts"][ends[:-1]]
        assert np.all(lengths[:-1][timed_out] == 1000)
        assert timed_out.sum() == (2 if env == "halfcheetah" else 0)
        # next_observations continue into observations inside an episode
        inside = np.setdiff1d(np.arange(n - 1), ends)
        np.testing.assert_array_equal(
            data["next_observations"][inside], data["observations"][inside + 1]
        )
        gym_env = make_gym_v2_env(env)
        gym_env.reset(seed=0)
        sim = gym_env.unwrapped
        for t in np.random.default_rng(0).choice(n, 25, replace=False):
            sim.set_state(data["infos/qpos"][t].astype(np.float64), data["infos/qvel"][t])
            obs, reward, terminated, _, _ = gym_env.step(data["actions"][t])
            np.testing.assert_allclose(obs, data["next_observations"][t], atol=2e-3)
            assert reward == pytest.approx(float(data["rewards"][t]), abs=2e-3)
            assert terminated == bool(data["terminals"][t])
        gym_env.close()
        again = generate_policy_data(env, "medium", n, seed=4, policy=path, progress=False)
        for key, values in data.items():
            np.testing.assert_array_equal(values, again[key])


def test_complete_episodes_leave_out_the_one_the_data_stops_inside(monkeypatch) -> None:
    import superb.data.generators.gym_policy as gym_policy

    monkeypatch.setattr(gym_policy, "MAX_EPISODE_STEPS", 4)
    # a terminated episode (3 steps), a true timeout (4), then one cut after 2 steps
    terminals = np.array([0, 0, 1, 0, 0, 0, 0, 0, 0], bool)
    timeouts = np.array([0, 0, 0, 0, 0, 0, 1, 0, 1], bool)
    arrays = {"terminals": terminals, "timeouts": timeouts, "rewards": np.arange(9.0)}
    kept = gym_policy.complete_episodes(arrays)
    np.testing.assert_array_equal(kept["rewards"], np.arange(7.0))
    ended = {
        **arrays,
        "terminals": np.r_[terminals[:-1], True],
        "timeouts": np.r_[timeouts[:-1], False],
    }
    assert len(gym_policy.complete_episodes(ended)["rewards"]) == 9  # it terminated: kept
    full = {k: v[:7] for k, v in arrays.items()}  # ends on the 4-step timeout: kept
    assert len(gym_policy.complete_episodes(full)["rewards"]) == 7
    with pytest.raises(DataError, match="2 steps hold no complete episode"):
        gym_policy.complete_episodes({k: v[7:] for k, v in arrays.items()})


def test_medium_expert_is_the_two_sets_complete_episodes(tmp_path, monkeypatch) -> None:
    """D4RL's medium-expert: walker2d-medium, then walker2d-expert (the shipped policies), each
    at half the size and the same seed, cut back to complete episodes; made from the cache's
    halves, which it leaves there."""
    from superb.data.generators.gym_policy import generate_policy_data
    from superb.data.raw_arrays import read_raw
    from superb.envs.datasets import generate
    from superb.envs.registry import resolve

    monkeypatch.setenv("SUPERB_DATA", str(tmp_path))
    n, seed = 3000, 2
    medium_path = generate(resolve("walker2d-medium"), n // 2, seed, progress=False)
    made = medium_path.stat().st_mtime_ns
    both = read_raw(generate(resolve("walker2d-medium-expert"), n, seed, progress=False))
    assert medium_path.stat().st_mtime_ns == made  # the cached half was read, not remade
    expert_path = medium_path.with_name(medium_path.name.replace("medium", "expert"))
    assert expert_path.exists()  # the other half was made into the cache
    medium, expert = read_raw(medium_path), read_raw(expert_path)
    direct = generate_policy_data("walker2d", "expert", n // 2, seed, progress=False)
    assert set(direct) == set(expert)
    for key, values in direct.items():  # the cache's file is the generator's arrays
        np.testing.assert_array_equal(values, expert[key])
    halves = []
    for half in (medium, expert):
        ends = np.flatnonzero(half["terminals"] | half["timeouts"])
        lengths = np.diff(np.r_[-1, ends])
        # the last episode is complete only if it terminated or ran 1000 steps
        complete = half["terminals"][-1] or lengths[-1] == 1000
        cut = n // 2 if complete else int(ends[-2]) + 1
        halves.append({k: v[:cut] for k, v in half.items()})
    assert set(both) == set(medium) and "infos/action_log_probs" in both
    for key, values in both.items():
        np.testing.assert_array_equal(values, np.concatenate([h[key] for h in halves]))
    ends = both["terminals"] | both["timeouts"]
    assert ends[len(halves[0]["rewards"]) - 1] and ends[-1]  # each half ends an episode


def test_behaviour_run_finds_its_medium_policy_and_resumes_exactly(tmp_path, monkeypatch):
    """The medium policy is the first evaluation at the threshold (read back from the log);
    medium-replay is the buffer up to it; a run killed after a checkpoint, or stopped at its
    medium policy (``until_medium``, between scheduled checkpoints), ends with the
    uninterrupted run's expert."""
    from superb.behaviour.medium_expert import train_behaviour
    from superb.behaviour.online_sac import OnlinePlan, read_log
    from superb.common.checkpoint import load_checkpoint
    from superb.data.generators.gym_policy import medium_replay_data

    plan = OnlinePlan(
        steps=900, seed_steps=300, chunk=150, checkpoint_every=600, eval_every=300, eval_steps=1
    )
    manifest = train_behaviour(tmp_path / "a", "hopper", plan, TINY, medium_score=0.5)
    evals = [r for r in read_log(tmp_path / "a") if r["kind"] == "eval"]
    assert [r["step"] for r in evals] == [300, 600, 900]
    first = next((r for r in evals if r["score_sampled"] >= 0.5), None)
    assert first is not None, "the tiny run should pass score 0.5 (random hopper: about 1)"
    assert manifest["medium"]["step"] == first["step"]
    replay = medium_replay_data(tmp_path / "a")
    assert len(replay["rewards"]) == first["step"]
    ends = replay["terminals"] | replay["timeouts"]
    assert ends[-1]
    short = medium_replay_data(tmp_path / "a", limit=100)
    assert len(short["rewards"]) == 100
    np.testing.assert_array_equal(short["actions"], replay["actions"][:100])
    assert short["terminals"][-1] or short["timeouts"][-1]  # it ends its last episode
    with np.load(tmp_path / "a" / "buffer.npz") as buffer:
        np.testing.assert_array_equal(replay["actions"], buffer["actions"][: first["step"]])
        np.testing.assert_array_equal(replay["terminals"], buffer["masks"][: first["step"]] == 0)

    # the choice can be made again from the log: a higher score, or one nothing reached
    from superb.behaviour.medium_expert import select_medium

    best = max(evals, key=lambda r: r["score_sampled"])
    again = select_medium(tmp_path / "a", best["score_sampled"])
    assert again["step"] == next(
        r["step"] for r in evals if r["score_sampled"] >= best["score_sampled"]
    )
    policy, _ = load_checkpoint(tmp_path / "a" / "medium.msgpack")
    saved, _ = load_checkpoint(tmp_path / "a" / "policies" / f"step-{again['step']:07d}.msgpack")
    for x, y in zip(jax.tree.leaves(policy), jax.tree.leaves(saved), strict=True):
        np.testing.assert_array_equal(x, y)
    # exported with a manifest whose mean-action return a numpy rollout of the file repeats
    from superb.behaviour.medium_expert import GymTask, export_policy
    from superb.data.generators.controller import Controller
    from superb.envs.scoring import d4rl_score

    manifest = export_policy(tmp_path / "a", "medium", tmp_path / "assets", episodes=3)
    assert manifest["step"] == again["step"] and manifest["env"] == "hopper"
    controller = Controller(tmp_path / "assets" / "hopper-medium.msgpack")
    returns = []
    for i in range(3):
        task = GymTask("hopper", seed=manifest["measured"]["seed"] + i)
        obs, total, done = task.reset(), 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = task.step(controller(obs))
            total, done = total + reward, terminated or truncated
        returns.append(total)
    measured = manifest["measured"]
    assert measured["return_mean_action"] == pytest.approx(np.mean(returns), rel=1e-3)
    assert measured["score_mean_action"] == pytest.approx(
        d4rl_score("hopper", np.mean(returns)), rel=1e-3
    )
    assert json.loads((tmp_path / "assets" / "hopper-medium.json").read_text()) == manifest

    assert select_medium(tmp_path / "a", 1e9) is None
    assert not (tmp_path / "a" / "medium.msgpack").exists()

    # killed a chunk past its checkpoint at 600: it continues from 600, and its log keeps
    # no record of the chunk it lost (every step once, as the uninterrupted run's)
    train_killed_between_checkpoints(
        monkeypatch,
        lambda: train_behaviour(tmp_path / "b", "hopper", plan, TINY, medium_score=0.5),
        kill_at=750,
    )
    a, _ = load_checkpoint(tmp_path / "a" / "expert.msgpack")
    b, _ = load_checkpoint(tmp_path / "b" / "expert.msgpack")
    assert_same_leaves(a, b)
    assert [(r["kind"], r["step"]) for r in read_log(tmp_path / "b")] == [
        (r["kind"], r["step"]) for r in read_log(tmp_path / "a")
    ]
    # stopped at the medium policy: a checkpoint there, no expert, the same medium-replay;
    # asked again it trains nothing more; without the flag it ends as the uninterrupted run
    stopped = train_behaviour(
        tmp_path / "u", "hopper", plan, TINY, medium_score=0.5, until_medium=True
    )
    assert stopped["stopped_at_medium"] and stopped["environment_steps"] == first["step"]
    assert stopped["medium"]["step"] == first["step"]
    assert not (tmp_path / "u" / "expert.msgpack").exists()
    for key, values in medium_replay_data(tmp_path / "u").items():
        np.testing.assert_array_equal(values, replay[key])
    again = train_behaviour(
        tmp_path / "u", "hopper", plan, TINY, medium_score=0.5, until_medium=True
    )
    assert again["environment_steps"] == first["step"]
    assert len(read_log(tmp_path / "u")) == len(
        [r for r in read_log(tmp_path / "a") if r["step"] <= first["step"]]
    )
    finished = train_behaviour(tmp_path / "u", "hopper", plan, TINY, medium_score=0.5)
    assert not finished["stopped_at_medium"] and finished["environment_steps"] == plan.steps
    u, _ = load_checkpoint(tmp_path / "u" / "expert.msgpack")
    assert_same_leaves(a, u)
    # a finished shorter run continued to more steps ends as the run asked for them at once
    shorter = OnlinePlan(**{**plan.__dict__, "steps": 600})
    train_behaviour(tmp_path / "c", "hopper", shorter, TINY, medium_score=0.5)
    longer = train_behaviour(tmp_path / "c", "hopper", plan, TINY, medium_score=0.5)
    c, _ = load_checkpoint(tmp_path / "c" / "expert.msgpack")
    assert_same_leaves(a, c)
    assert longer["medium"]["step"] == first["step"]
    assert [r["step"] for r in read_log(tmp_path / "c") if r["kind"] == "eval"] == [300, 600, 900]
    # another env name in the same folder is refused
    from superb.errors import SuperbError

    with pytest.raises(SuperbError, match=r"env\.name"):
        train_behaviour(tmp_path / "b", "walker2d", plan, TINY, medium_score=0.5)


def test_medium_replay_without_a_run_is_one_clear_line(tmp_path, monkeypatch) -> None:
    from superb.envs import datasets

    monkeypatch.setenv("SUPERB_DATA", str(tmp_path))
    with pytest.raises(DataError, match=r"train-behaviour hopper --seed 0") as error:
        datasets.load("hopper-medium-replay", progress=False)
    assert "\n" not in str(error.value)
    assert not (tmp_path / "generated").exists() or not list((tmp_path / "generated").iterdir())


def test_export_command_names_no_folder_of_the_machine_it_ran_on(tmp_path, monkeypatch) -> None:
    # the manifest ships with the package: a run in the data folder is written as
    # $SUPERB_DATA/..., the default --to (the package's assets) is left out
    from superb.cli.data import export_command

    monkeypatch.setenv("SUPERB_DATA", str(tmp_path / "data"))
    run, assets = tmp_path / "data" / "behaviour" / "hopper-seed0", tmp_path / "assets"
    run.mkdir(parents=True)
    assert export_command(run, "medium", None, 20, assets=assets) == (
        "superb data export-behaviour $SUPERB_DATA/behaviour/hopper-seed0 --level medium"
        " --episodes 20"
    )
    assert export_command(run, "expert", assets, 5, assets=assets).endswith("--episodes 5")
    mine = tmp_path / "mine"
    assert export_command(Path("runs/b"), "medium", mine, 20, assets=assets) == (
        f"superb data export-behaviour runs/b --level medium --episodes 20 --to {mine}"
    )
