"""Policy evaluation in the real simulator, all episodes stepped in lockstep.

Every step the policy is called once for the whole batch of running episodes. The target
return it is conditioned on follows a :class:`TargetRule`:

* dynamic (Section 3.5): ``g*(s) = top quantiles of V(G|s) + delta``, recomputed from the
  final return model at every step;
* static: a fixed ``g_0``, then ``g <- (g - r) / gamma`` after every reward.

Reported per episode: the return (environment rewards, undiscounted), success (the env's
``info['success']`` at any step, for mazes), the final distance to the goal (mazes), and the
length. The dataset's reward transform is applied to the environment's rewards before the
static rule decrements the target, so that targets and labels share one scale.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from superb.core.returns import transform_rewards
from superb.errors import SuperbError

__all__ = ["EpisodeResults", "TargetRule", "evaluate_policy", "summarize"]

PolicyFn = Callable[[np.ndarray, np.ndarray | None], np.ndarray]


@dataclass(frozen=True)
class TargetRule:
    """How the conditioning return is chosen during an episode (None for BC)."""

    kind: str  # "dynamic" | "static" | "none"
    model: Any = None  # QRNModel for dynamic targets
    delta: float = 0.0
    aggregate: str = "mean"
    top_k: int = 5
    value: float = 0.0  # static start target
    gamma: float = 1.0
    reward_transform: str = "identity"
    # Targets are clipped to the feasible returns [low, high]: with -1 rewards the static rule
    # (g - r) / gamma grows past the best possible return 0, asking for the impossible.
    low: float = -np.inf
    high: float = np.inf

    def initial(self, observations: np.ndarray) -> np.ndarray | None:
        if self.kind == "none":
            return None
        if self.kind == "static":
            return self._clip(np.full(len(observations), float(self.value)))
        return self._dynamic(observations)

    def _clip(self, targets: np.ndarray) -> np.ndarray:
        return np.clip(targets, self.low, self.high)

    def update(
        self, targets: np.ndarray | None, observations: np.ndarray, rewards: np.ndarray
    ) -> np.ndarray | None:
        if self.kind == "none" or targets is None:
            return None
        if self.kind == "static":
            from superb.core.targets import static_target_update

            return self._clip(
                static_target_update(
                    targets, transform_rewards(rewards, self.reward_transform), self.gamma
                )
            )
        return self._dynamic(observations)

    def _dynamic(self, observations: np.ndarray) -> np.ndarray:
        from superb.core.targets import dynamic_targets

        return self._clip(
            dynamic_targets(
                self.model,
                observations,
                delta=self.delta,
                aggregate=self.aggregate,
                top_k=self.top_k,
            )
        )


@dataclass(frozen=True)
class EpisodeResults:
    returns: np.ndarray
    successes: np.ndarray
    final_distances: np.ndarray  # NaN where the env has no goal
    lengths: np.ndarray
    start_targets: np.ndarray  # the target each episode started with (NaN for BC)


def _seed_position_noise(env: Any, seed: int) -> None:
    """OGBench's mazes draw start-position noise from the global ``np.random``, so results
    would depend on what ran before in the process; give each env its own seeded stream of
    the same law instead."""
    unwrapped = env.unwrapped
    if hasattr(unwrapped, "add_noise") and hasattr(unwrapped, "_noise"):
        from superb.data.generators.pointmaze import PositionNoise

        noise = PositionNoise(unwrapped._noise * unwrapped._maze_unit / 4)
        noise.rng = np.random.default_rng(seed)
        unwrapped.add_noise = noise


def _goal_distance(env: Any) -> float:
    unwrapped = env.unwrapped
    goal = getattr(unwrapped, "cur_goal_xy", None)
    if goal is None or not hasattr(unwrapped, "get_xy"):
        return float("nan")
    return float(np.linalg.norm(np.asarray(unwrapped.get_xy()) - np.asarray(goal)))


def evaluate_policy(
    policy: PolicyFn,
    targets: TargetRule,
    make_env: Callable[[], Any],
    episodes: int,
    *,
    seed: int = 0,
    progress: bool = False,
) -> EpisodeResults:
    """Run ``episodes`` episodes in lockstep; env ``i`` is reset with seed ``seed + i``."""
    if episodes < 1:
        raise SuperbError(f"episodes must be >= 1, got {episodes}")
    envs = [make_env() for _ in range(episodes)]
    for i, env in enumerate(envs):
        _seed_position_noise(env, seed + i)
    try:
        obs = np.stack([env.reset(seed=seed + i)[0] for i, env in enumerate(envs)])
        obs = obs.astype(np.float32)
        goal = targets.initial(obs)
        start_targets = np.full(episodes, np.nan) if goal is None else goal.copy()
        active = np.ones(episodes, dtype=bool)
        returns = np.zeros(episodes)
        successes = np.zeros(episodes, dtype=bool)
        lengths = np.zeros(episodes, dtype=np.int64)
        distances = np.full(episodes, np.nan)
        bar = None
        if progress:
            from tqdm.auto import tqdm

            bar = tqdm(desc="evaluate", unit="step", leave=False)
        while active.any():
            # The policy and the targets see the whole batch every step (finished episodes
            # included) so that their compiled shapes never change.
            actions = policy(obs, goal)
            rewards = np.zeros(episodes)
            for i in np.flatnonzero(active):
                next_obs, reward, terminated, truncated, info = envs[i].step(actions[i])
                obs[i] = next_obs
                rewards[i] = reward
                returns[i] += reward
                lengths[i] += 1
                successes[i] |= bool(info.get("success", False))
                if terminated or truncated:
                    active[i] = False
                    distances[i] = info.get("goal_distance", _goal_distance(envs[i]))
            if goal is not None:
                goal = np.where(active, targets.update(goal, obs, rewards), goal)
            if bar is not None:
                bar.update(1)
                bar.set_postfix(running=int(active.sum()), success=int(successes.sum()))
        if bar is not None:
            bar.close()
    finally:
        for env in envs:
            env.close()
    return EpisodeResults(returns, successes, distances, lengths, start_targets)


def summarize(results: EpisodeResults, score: Callable[[float, float], float]) -> dict[str, float]:
    """Means over episodes; ``score(mean return, success rate)`` gives the normalized score."""
    success = float(results.successes.mean())
    mean_return = float(results.returns.mean())
    distances = results.final_distances
    return {
        "score": score(mean_return, success),
        "success": success,
        "return": mean_return,
        "final_distance": float(np.nanmean(distances))
        if np.isfinite(distances).any()
        else float("nan"),
        "length": float(results.lengths.mean()),
        "start_target": float(np.nanmean(results.start_targets))
        if np.isfinite(results.start_targets).any()
        else float("nan"),
        "episodes": int(results.returns.size),
    }
