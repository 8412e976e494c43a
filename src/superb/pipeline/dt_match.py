"""The start target at which a trained Decision Transformer acts most like the data's best
episodes: ``targets.dt_rule=match`` (the ``dt`` column) and ``targets.dtsb_rule=match``
(DT on SUPERB's labels).

Why. A DT conditioned on a return it reads as "poor" can stand still: on
halfcheetah-medium-replay, DT on SB(2)'s labels opens with near-zero actions for every start
target up to 10,000 and scores 2.2 at 6,000, 21.2 from SB(2)'s dynamic targets and 36.4 at
12,000. The target that works can be read off the trained DT without the simulator: feed it
the opening ``context`` steps of the dataset's best episodes teacher-forced (their own states
and actions) with the return-to-go tokens the evaluation's static rule would give from a
start target ``G`` along those steps' stored rewards, and take the ``G`` whose predicted
actions are nearest the episodes' (mean squared error over all steps). The evaluation then
runs the static rule from that ``G``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from superb.agents.dt import DTModel, predict_actions
from superb.core.targets import TargetRule
from superb.errors import SuperbError

__all__ = [
    "MATCH_EPISODES",
    "MATCH_POINTS",
    "EpisodeWindows",
    "Match",
    "action_errors",
    "best_episode_windows",
    "candidate_targets",
    "match_start_target",
    "window_returns_to_go",
]

MATCH_EPISODES = 10  # the highest-return episodes whose openings the DT is asked to repeat
MATCH_POINTS = 41  # candidate start targets, evenly spaced (candidate_targets)


@dataclass(frozen=True)
class EpisodeWindows:
    """The first ``L`` steps of ``B`` episodes: states ``(B, L, obs_dim)``, actions ``(B, L,
    act_dim)``, stored rewards ``(B, L)``, and each episode's whole return ``(B,)``."""

    states: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    returns: np.ndarray


def best_episode_windows(
    observations: np.ndarray,
    actions: np.ndarray,
    rewards: np.ndarray,
    episode_starts: np.ndarray,
    best: int,
    length: int,
) -> EpisodeWindows:
    """The first ``length`` steps of the ``best`` highest-return episodes at least that long
    (``episode_starts``: each episode's first step, then the number of steps, as
    :class:`superb.data.trajectories.Trajectories`); ties keep the earlier episode. A
    one-line error when no episode is long enough."""
    bounds = np.asarray(episode_starts)
    starts, ends = bounds[:-1], bounds[1:]
    returns = np.add.reduceat(rewards, starts) if starts.size else np.zeros(0)
    long_enough = np.flatnonzero(ends - starts >= length)
    if long_enough.size == 0:
        raise SuperbError(f"no episode of the dataset has the DT's {length} steps of context")
    chosen = long_enough[np.argsort(-returns[long_enough], kind="stable")[:best]]
    steps = starts[chosen][:, None] + np.arange(length)
    return EpisodeWindows(observations[steps], actions[steps], rewards[steps], returns[chosen])


def candidate_targets(labels: np.ndarray, points: int = MATCH_POINTS) -> np.ndarray:
    """``points`` start targets evenly from the least label to the largest plus the labels'
    range: a DT may need a target past every label it saw (halfcheetah: CORL's 12,000
    against the buffer's best return of 5,010)."""
    low, high = float(np.min(labels)), float(np.max(labels))
    return np.linspace(low, high + (high - low), points)


def window_returns_to_go(rule: TargetRule, start: float, windows: EpisodeWindows) -> np.ndarray:
    """The return-to-go token at every step of ``windows`` ``(B, L)`` when the static form
    of ``rule`` (its discount, reward transform and clipping) starts at ``start`` and is told
    each step's stored reward, as the evaluation tells it the env's."""
    static = dataclasses.replace(rule, kind="static", value=float(start))
    count, length = windows.rewards.shape
    tokens = np.empty((count, length))
    targets = static.initial(windows.states[:, 0])
    for t in range(length):
        tokens[:, t] = targets
        targets = static.update(targets, windows.states[:, t], windows.rewards[:, t])
    return tokens


def action_errors(
    model: DTModel, windows: EpisodeWindows, returns_to_go: np.ndarray
) -> tuple[float, float, float]:
    """(first-step MSE, all-steps MSE, mean |first predicted action|) of ``model`` fed
    ``windows`` teacher-forced with ``returns_to_go`` ``(B, L)`` against their actions."""
    count, length = returns_to_go.shape
    timesteps = np.broadcast_to(np.arange(length), (count, length))
    mask = np.ones((count, length), bool)
    predicted = predict_actions(
        model, returns_to_go, windows.states, windows.actions, timesteps, mask
    )
    error = ((predicted - windows.actions) ** 2).mean(axis=2)
    return float(error[:, 0].mean()), float(error.mean()), float(np.abs(predicted[:, 0]).mean())


@dataclass(frozen=True)
class Match:
    """The chosen start ``target`` and, per candidate (clipped, ascending), its
    :func:`action_errors`."""

    target: float
    candidates: np.ndarray
    errors: list[tuple[float, float, float]]


def match_start_target(
    model: DTModel, windows: EpisodeWindows, rule: TargetRule, candidates: np.ndarray
) -> Match:
    """The candidate start target with the least all-steps action error (the least such
    candidate on a tie). Candidates are first clipped to ``rule``'s feasible range and
    deduplicated: past its bounds they would all give the same tokens."""
    candidates = np.unique(np.clip(np.asarray(candidates, dtype=np.float64), rule.low, rule.high))
    errors = [
        action_errors(model, windows, window_returns_to_go(rule, g, windows)) for g in candidates
    ]
    best = int(np.argmin([every for _, every, _ in errors]))
    return Match(float(candidates[best]), candidates, errors)
