"""SUPERB relabelling: the backward induction of Appendix B.1 over a whole dataset.

Given a proposed return for the state every step leads to (from a return model V(G|s)),
every step's label becomes the best of its own trajectory's continuation and the proposal:

    label_i = max(r_i + gamma * label_{i+1}, r_i + gamma * proposal_{i+1})

End-of-episode rules (``rule``):

``"paper"``
    Exactly Appendix B.1: the last step of every episode is labelled ``r_i`` alone.
    What the paper presets and the ablations select.
``"bootstrap"`` (default)
    A terminal last step is labelled ``r_i``; the last step of a timed-out episode takes
    ``r_i + gamma * max(floor, proposal(next_observation))``. With negative per-step rewards
    and short truncated episodes the paper rule labels every episode's final steps as if they
    were near the goal (the return after a timeout is taken to be 0, the best possible), the
    return model learns that every state is near the goal and augmentation inflates all labels;
    measured on OGBench-style point-maze stitch data, every method then scores 0
    (DESIGN.md section 9). Bootstrapping the timeout fixes that.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from superb.data import Trajectories
from superb.errors import SuperbError
from superb.returns import backward_induction, check_gamma

__all__ = ["END_RULES", "paper_relabel_loop", "relabel"]

EndRule = Literal["paper", "bootstrap"]
END_RULES: tuple[str, ...] = ("paper", "bootstrap")


def relabel(
    data: Trajectories,
    next_proposals: np.ndarray,
    gamma: float,
    *,
    rule: EndRule | str = "bootstrap",
    floor: float = -np.inf,
    rewards: np.ndarray | None = None,
) -> np.ndarray:
    """SUPERB labels for every step of every episode (float64), in one compiled scan.

    ``next_proposals[i]`` is the proposed return of the state step ``i`` leads to: the next
    step's observation inside an episode, the episode's ``next_observation`` after its last
    step (see :meth:`Trajectories.successor_observations`); the last-step entries are only
    read by the ``bootstrap`` rule on timeouts; ``-inf`` means no proposal. ``floor`` is the
    least return a state can have (``-1/(1-gamma)`` for ``r - 1`` rewards; ``-inf`` for none).
    ``rewards`` overrides ``data.rewards`` (for transformed rewards).
    """
    gamma = check_gamma(gamma)
    rewards = data.rewards if rewards is None else np.asarray(rewards)
    next_proposals = np.asarray(next_proposals, dtype=np.float64)
    for name, array in (("rewards", rewards), ("next_proposals", next_proposals)):
        if array.shape != (data.num_steps,):
            raise SuperbError(f"{name} must have shape ({data.num_steps},), got {array.shape}")
    if np.isnan(next_proposals).any() or np.isposinf(next_proposals).any():
        raise SuperbError("next_proposals contain NaN or +inf (-inf means: no proposal)")
    if rule == "paper":
        tails = np.zeros(data.num_steps)
    elif rule == "bootstrap":
        tails = np.where(data.timeouts, np.maximum(floor, next_proposals), 0.0)
    else:
        raise SuperbError(f"unknown end-of-episode rule '{rule}' (choose from {END_RULES})")
    return backward_induction(rewards, next_proposals, data.is_last, tails, gamma)


def paper_relabel_loop(
    rewards: np.ndarray, proposed_labels: np.ndarray, discount_factor: float
) -> list[float]:
    """Appendix B.1's ``qr_augmented_return_labels`` for one trajectory, transcribed as is.

    ``proposed_labels[i]`` is the proposal for the suffix starting at step ``i`` (its first
    observation). A slow reference: tests and benchmarks compare :func:`relabel` with it.
    """
    returns = []
    ret = 0.0
    traj_len = len(rewards)
    for i in reversed(range(traj_len)):
        ret *= discount_factor
        ret += float(rewards[i])
        if i + 1 < traj_len:
            ret = max(ret, float(rewards[i]) + discount_factor * proposed_labels[i + 1])
        returns.append(ret)
    returns = list(reversed(returns))
    return returns
