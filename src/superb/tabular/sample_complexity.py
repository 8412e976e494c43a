"""Proposition 2a: valuing every trajectory of a stochastic N-step Chain MDP.

Every action ``a`` in state ``s_t`` pays a Bernoulli reward with mean ``mu[t, a] ~ U(0, 1)``
(drawn per seed), so rewards lie in ``[0, 1]`` and ``G(tau) in [0, N]``. A dataset holds ``n``
sampled episodes of each of the ``b^N`` trajectories, ``m = N b^N n`` one-step samples in all.
Two estimators of every trajectory's expected return, on the same dataset:

* **Monte-Carlo** (plain RvS): the mean of the trajectory's own ``n`` returns.
* **Bootstrapped** (Lemma 1): the sum over steps of the mean reward of each one-step segment
  ``(s_t, a_t)``, pooled over all episodes that contain it (``l = m / (b N)`` samples each).

For each dataset size the experiment records the largest absolute error over all ``b^N``
trajectories, and Hoeffding's bounds from Proposition 2a at confidence ``1 - delta``:
``eps_MC = N sqrt(log(2 b^N / delta) / (2 n))`` and ``eps_B = N sqrt(log(2 b N / delta) / (2 l))``.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from superb.errors import SuperbError

__all__ = ["SampleComplexityRow", "bootstrap_estimates", "hoeffding_bounds", "run_experiment"]


@dataclass(frozen=True)
class SampleComplexityRow:
    seed: int
    episodes_per_trajectory: int
    transitions: int
    monte_carlo_max_error: float
    bootstrap_max_error: float
    monte_carlo_bound: float
    bootstrap_bound: float


def all_trajectories(length: int, branching: int) -> np.ndarray:
    """Every action sequence, shape ``(b^N, N)``."""
    return np.array(list(itertools.product(range(branching), repeat=length)), dtype=np.int64)


def bootstrap_estimates(
    trajectories: np.ndarray, rewards: np.ndarray, branching: int
) -> np.ndarray:
    """Lemma 1 (B)(3): per trajectory, the sum of its segments' pooled mean rewards.

    ``trajectories``: ``(T, N)`` action sequences; ``rewards``: ``(T, n, N)`` sampled rewards
    (``n`` episodes of each trajectory). Returns ``(T,)``.
    """
    num_traj, n, length = rewards.shape
    steps = np.broadcast_to(np.arange(length), (num_traj, n, length))
    actions = np.broadcast_to(trajectories[:, None, :], (num_traj, n, length))
    flat = steps * branching + actions
    sums = np.bincount(flat.ravel(), rewards.ravel(), minlength=length * branching)
    counts = np.bincount(flat.ravel(), minlength=length * branching)
    with np.errstate(invalid="ignore"):
        means = (sums / counts).reshape(length, branching)
    return means[np.arange(length), trajectories].sum(axis=1)


def hoeffding_bounds(
    length: int, branching: int, episodes_per_trajectory: int, delta: float
) -> tuple[float, float]:
    """Proposition 2a's (A) Monte-Carlo and (B) bootstrapped error bounds."""
    n = episodes_per_trajectory
    per_segment = branching ** (length - 1) * n
    mc = length * np.sqrt(np.log(2 * branching**length / delta) / (2 * n))
    boot = length * np.sqrt(np.log(2 * branching * length / delta) / (2 * per_segment))
    return float(mc), float(boot)


def run_experiment(
    length: int = 4,
    branching: int = 3,
    episodes_per_trajectory: tuple[int, ...] = (1, 2, 4, 8, 16, 32, 64),
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4),
    delta: float = 0.05,
) -> list[SampleComplexityRow]:
    """Max per-trajectory error of both estimators for every dataset size and seed."""
    if length < 1 or branching < 1:
        raise SuperbError(f"length and branching must be >= 1, got {length}, {branching}")
    if branching**length > 100_000:
        raise SuperbError(f"{branching}^{length} trajectories are too many to enumerate")
    if not 0 < delta < 1:
        raise SuperbError(f"delta must be in (0, 1), got {delta}")
    trajectories = all_trajectories(length, branching)
    rows = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        mu = rng.uniform(size=(length, branching))
        true_returns = mu[np.arange(length), trajectories].sum(axis=1)
        seg_means = mu[np.arange(length), trajectories]  # (T, N)
        for n in episodes_per_trajectory:
            samples = rng.random((len(trajectories), n, length)) < seg_means[:, None, :]
            rewards = samples.astype(np.float64)
            mc = rewards.sum(axis=2).mean(axis=1)
            boot = bootstrap_estimates(trajectories, rewards, branching)
            mc_bound, boot_bound = hoeffding_bounds(length, branching, n, delta)
            rows.append(
                SampleComplexityRow(
                    seed=seed,
                    episodes_per_trajectory=n,
                    transitions=length * len(trajectories) * n,
                    monte_carlo_max_error=float(np.abs(mc - true_returns).max()),
                    bootstrap_max_error=float(np.abs(boot - true_returns).max()),
                    monte_carlo_bound=mc_bound,
                    bootstrap_bound=boot_bound,
                )
            )
    return rows


def plot_rows(rows: list[SampleComplexityRow], path: str, title: str) -> None:
    """Max error vs dataset size (mean and range over seeds) with both bounds, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from superb.common.atomic import atomic_path

    sizes = sorted({r.transitions for r in rows})

    def series(attr: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        values = [[getattr(r, attr) for r in rows if r.transitions == m] for m in sizes]
        return (
            np.array([np.mean(v) for v in values]),
            np.array([np.min(v) for v in values]),
            np.array([np.max(v) for v in values]),
        )

    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=120)
    for attr, bound, label, color in (
        ("monte_carlo_max_error", "monte_carlo_bound", "Monte-Carlo (plain RvS)", "tab:red"),
        ("bootstrap_max_error", "bootstrap_bound", "bootstrapped (SUPERB, Lemma 1)", "tab:blue"),
    ):
        mean, low, high = series(attr)
        ax.plot(sizes, mean, "o-", color=color, label=f"{label}: max error")
        ax.fill_between(sizes, low, high, color=color, alpha=0.2)
        ax.plot(sizes, series(bound)[0], "--", color=color, label=f"{label}: Hoeffding bound")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("dataset size (one-step samples)")
    ax.set_ylabel("max |estimate - true return| over all trajectories")
    ax.set_title(f"{title}\n(line: mean over seeds, band: min to max)", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
