"""Proposition 2: coverage of the N-step Chain MDP's trajectory space by augmented labels.

The chain (Figure 2) has states ``s_0 .. s_N``; in each of the first ``N`` states ``b``
actions all lead to the next state, so there are ``b^N`` trajectories, one per action
sequence. The dataset holds ``b`` trajectories that together contain every one-step segment
``(s_t, a)`` exactly once: trajectory ``j`` takes action ``(j + t) mod b`` in ``s_t``.

**Represented.** Every augmented label is the return of a concrete (possibly stitched)
trajectory: a prefix of one dataset trajectory from ``s_t`` to ``s_k`` followed, through the
n-step TD relation ``G(tau_1 tau_2) = G(tau_1) + gamma^|tau_1| G(tau_2)``, by a label of the
return model at ``s_k``, itself such a trajectory. Following Lemma 1, a label formed this way
*is* the return estimate of that stitched trajectory (augmentation and bootstrapping are the
same estimator). A trajectory ``tau`` of the chain is **represented after iteration n** when
the distributional return model ``V(G|s_0)`` built from the labels after iteration ``n``
holds a label whose stitched trajectory is ``tau``. Trajectories are compared by their action
sequences (Proposition 2: "two trajectories with the same actions taken in every state are
equivalent"). Coverage is the fraction of the ``b^N`` trajectories that are represented.

Here V keeps *every* label (its whole empirical distribution), not only the top quantiles
SUPERB samples from: coverage measures what the augmented label distribution can express.
With this dataset each iteration adds one stitch, a trajectory needing ``c`` switches between
dataset trajectories is represented from iteration ``c`` on, and coverage reaches 1 at
iteration ``N - 1``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from superb.errors import SuperbError

__all__ = ["ChainCoverage", "chain_coverage", "chain_dataset_actions"]

ActionSequence = tuple[int, ...]


def chain_dataset_actions(length: int, branching: int) -> np.ndarray:
    """The dataset's action table: row ``j`` is trajectory ``j``'s actions in ``s_0..s_{N-1}``."""
    return (np.arange(branching)[:, None] + np.arange(length)[None, :]) % branching


@dataclass(frozen=True)
class ChainCoverage:
    length: int
    branching: int
    coverage: tuple[float, ...]  # coverage[n]: after iteration n (0 = Monte-Carlo labels)
    represented: tuple[int, ...]  # number of represented trajectories per iteration
    best_label: tuple[float, ...]  # the largest label at s_0 per iteration
    optimal_return: float


def chain_coverage(
    length: int, branching: int, iterations: int | None = None, *, seed: int = 0
) -> ChainCoverage:
    """Label-set propagation on the chain: which trajectories the labels at ``s_0`` represent.

    Rewards are deterministic, ``r(s_t, a) ~ U(0, 1)`` drawn once from ``seed`` (they only give
    the labels values; coverage depends on the action sequences alone). ``iterations``
    defaults to ``length - 1``, when coverage is complete.
    """
    if length < 1 or branching < 1:
        raise SuperbError(f"length and branching must be >= 1, got {length}, {branching}")
    if branching**length > 2_000_000:
        raise SuperbError(f"{branching}^{length} trajectories are too many to enumerate")
    iterations = max(length - 1, 0) if iterations is None else iterations
    rewards = np.random.default_rng(seed).uniform(size=(length, branching))
    data = chain_dataset_actions(length, branching)

    def returns(sequences: set[ActionSequence], start: int) -> float:
        return max(sum(rewards[start + k, a] for k, a in enumerate(seq)) for seq in sequences)

    # model[t]: the stitched trajectories (action suffixes from s_t) whose labels V(G|s_t)
    # holds. Iteration 0: the Monte-Carlo labels, i.e. the dataset's own suffixes.
    model = [{tuple(int(a) for a in row[t:]) for row in data} for t in range(length)]
    represented = [len(model[0])]
    best = [returns(model[0], 0)]
    for _ in range(iterations):
        new_model: list[set[ActionSequence]] = [set() for _ in range(length)]
        for row in data:
            # Backward induction along one dataset trajectory: the suffix labels from s_t are
            # its own action a_t followed by its own labels from s_{t+1} or by V(G|s_{t+1}).
            own: set[ActionSequence] = {()}
            for t in range(length - 1, -1, -1):
                continuations = own | model[t + 1] if t + 1 < length else own
                own = {(int(row[t]), *rest) for rest in continuations}
                new_model[t] |= own
        model = new_model
        represented.append(len(model[0]))
        best.append(returns(model[0], 0))
    total = branching**length
    return ChainCoverage(
        length=length,
        branching=branching,
        coverage=tuple(count / total for count in represented),
        represented=tuple(represented),
        best_label=tuple(best),
        optimal_return=float(rewards.max(axis=1).sum()),
    )
