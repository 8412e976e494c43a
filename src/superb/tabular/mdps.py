"""The paper's worked examples as datasets: Figure 1 and Proposition 1's necessity chain."""

from __future__ import annotations

from superb.tabular.core import TabularDataset

__all__ = ["FIGURE1_OPTIMAL_PATH", "figure1_dataset", "necessity_dataset"]

# (episode, state, action, reward): one MDP and dataset consistent with Figure 1. The blue
# policy goes left and earns 12 or 15, the red one goes right and earns 12; the optimal path
# s0 -left-> s1 -> s3 -> s4 earns 5 + 5 + 10 = 20, which no dataset trajectory does.
_FIGURE1_ROWS = (
    ("blue-1", "s0", "left", 5.0),
    ("blue-1", "s1", "to-s2", 7.0),
    ("blue-2", "s0", "left", 5.0),
    ("blue-2", "s1", "to-s3", 5.0),
    ("blue-2", "s3", "to-end", 5.0),
    ("red", "s0", "right", 2.0),
    ("red", "s3", "to-s4", 10.0),
)

# The (state, action) steps of the optimal path, in order.
FIGURE1_OPTIMAL_PATH = (("s0", "left"), ("s1", "to-s3"), ("s3", "to-s4"))


def figure1_dataset() -> TabularDataset:
    """The Figure-1 dataset: three episodes, every one ending in a terminal state."""
    episodes, states, actions, rewards = zip(*_FIGURE1_ROWS, strict=True)
    return TabularDataset.from_rows(episodes, states, actions, rewards)


def necessity_dataset(stitches: int) -> TabularDataset:
    """Proposition 1's construction for ``K = stitches``.

    A chain ``c0 -> c1 -> ... -> cK -> end``; in every state action ``good`` earns 1 and
    ``bad`` earns 0, and both lead to the next state, so the single optimal trajectory takes
    ``good`` everywhere and earns ``K + 1``. Its ``K + 1`` one-step segments are each held by
    a different behaviour policy: policy ``j`` takes ``good`` only in ``c_j`` and leaves the
    optimal path right after that segment. No trajectory holds two optimal segments, so every
    Monte-Carlo label is at most 1, and since one SUPERB iteration adds at most one stitch to a
    label, the optimal return first appears at the start state after exactly ``K`` iterations.
    """
    if stitches < 1:
        raise ValueError(f"stitches must be >= 1, got {stitches}")
    episodes, states, actions, rewards = [], [], [], []
    for policy in range(stitches + 1):
        for step in range(stitches + 1):
            good = step == policy
            episodes.append(f"policy-{policy}")
            states.append(f"c{step}")
            actions.append("good" if good else "bad")
            rewards.append(1.0 if good else 0.0)
    return TabularDataset.from_rows(episodes, states, actions, rewards)
