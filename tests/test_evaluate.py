"""The lockstep evaluator on a tiny hand-made environment with known outcomes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from superb.core.targets import TargetRule
from superb.envs.evaluate import evaluate_policy, summarize


class Corridor(gym.Env):
    """Position x starts at 0; each step moves it by the action; reward -1 per step, 0 and
    success (terminal) when x >= 3; truncated after 6 steps."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (1,), np.float32)
    action_space = gym.spaces.Box(-1, 1, (1,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.x, self.t = 0.0, 0
        return np.array([self.x], np.float32), {}

    def step(self, action: np.ndarray):
        self.x += float(action[0])
        self.t += 1
        success = self.x >= 3
        reward = 0.0 if success else -1.0
        info = {"success": success, "goal_distance": max(0.0, 3 - self.x)}
        return np.array([self.x], np.float32), reward, success, self.t >= 6 and not success, info


def test_lockstep_outcomes_and_static_targets() -> None:
    seen_targets: list[np.ndarray] = []

    def policy(obs: np.ndarray, targets: np.ndarray | None) -> np.ndarray:
        assert obs.shape == (3, 1)  # the whole batch every step
        seen_targets.append(targets.copy())
        speeds = np.array([[1.0], [0.5], [0.0]])  # reaches x=3 after 3 steps, 6 steps, never
        return speeds

    rule = TargetRule("static", value=-2.0, gamma=0.5, reward_transform="identity")
    results = evaluate_policy(policy, rule, lambda seed: Corridor(), 3, seed=10)
    np.testing.assert_array_equal(results.lengths, [3, 6, 6])
    np.testing.assert_array_equal(results.successes, [True, True, False])
    np.testing.assert_array_equal(results.returns, [-2.0, -5.0, -6.0])
    np.testing.assert_allclose(results.final_distances, [0.0, 0.0, 3.0])
    np.testing.assert_array_equal(results.start_targets, [-2.0] * 3)
    # static rule: g <- (g - r) / gamma with r = -1 (-2 is its fixed point at gamma 0.5)
    rule = TargetRule("static", value=1.0, gamma=0.5, reward_transform="identity")
    seen_targets.clear()
    evaluate_policy(policy, rule, lambda seed: Corridor(), 3, seed=10)
    np.testing.assert_allclose(seen_targets[0], [1.0, 1.0, 1.0])
    np.testing.assert_allclose(seen_targets[1], [4.0, 4.0, 4.0])  # (1 + 1) / 0.5
    np.testing.assert_allclose(seen_targets[2], [10.0, 10.0, 10.0])
    # episode 0 ends on step 3 with reward 0: its target stops changing afterwards
    assert seen_targets[3][0] == 10.0 and seen_targets[3][1] == 22.0
    summary = summarize(results, lambda ret, success: 100 * success)
    assert summary["success"] == pytest.approx(2 / 3) and summary["episodes"] == 3
    assert summary["score"] == pytest.approx(200 / 3)


def test_bc_gets_no_targets() -> None:
    def policy(obs: np.ndarray, targets: np.ndarray | None) -> np.ndarray:
        assert targets is None
        return np.ones((len(obs), 1))

    results = evaluate_policy(policy, TargetRule("none"), lambda seed: Corridor(), 2)
    assert results.successes.all() and np.isnan(results.start_targets).all()


def test_clipped_static_targets_stay_feasible() -> None:
    seen: list[np.ndarray] = []

    def policy(obs: np.ndarray, targets: np.ndarray | None) -> np.ndarray:
        seen.append(targets.copy())
        return np.zeros((len(obs), 1))

    # -1 rewards push (g - r) / gamma upwards; clipped at the best feasible return 0
    rule = TargetRule("static", value=-1.0, gamma=0.5, low=-10.0, high=0.0)
    evaluate_policy(policy, rule, lambda seed: Corridor(), 1)
    np.testing.assert_array_equal([t[0] for t in seen], [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0])


def test_clipped_dynamic_targets_never_ask_for_more_than_the_best_return() -> None:
    """The return model puts every state near -1; + delta 5 asks for about +4, above the best
    feasible return 0 (what the quick preset's clip prevents), and - delta 50 for -51."""
    from superb.core.qrn import QRNConfig, train_qrn

    rng = np.random.default_rng(0)
    observations = rng.uniform(-1, 4, (512, 1)).astype(np.float32)
    labels = np.full(512, -1.0) + rng.normal(0, 0.05, 512)
    config = QRNConfig(members=1, hidden=(16,), epochs=30, batch_size=64)
    model = train_qrn(observations, labels, config, seed=0)
    seen: list[np.ndarray] = []

    def policy(obs: np.ndarray, targets: np.ndarray | None) -> np.ndarray:
        seen.append(targets.copy())
        return np.full((len(obs), 1), 0.5)

    for delta, clipped in ((5.0, 0.0), (-50.0, -10.0)):
        for bounds, expect_clipped in (({}, False), ({"low": -10.0, "high": 0.0}, True)):
            seen.clear()
            rule = TargetRule("dynamic", model=model, delta=delta, top_k=1, **bounds)
            evaluate_policy(policy, rule, lambda seed: Corridor(), 2)
            values = np.concatenate(seen)
            if expect_clipped:
                np.testing.assert_array_equal(values, clipped)
            else:  # about -1 + delta: the model's estimate, unclipped
                assert np.all(np.abs(values - (delta - 1.0)) < 0.5), values
