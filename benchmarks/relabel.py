"""Seconds per 1M transitions for the SUPERB relabel kernel, against the paper's Python loop.

Run: ``.venv/bin/python benchmarks/relabel.py [--steps N]``. Layouts: OGBench stitch-like
(200-step episodes) and navigate-like (1000-step episodes). Besides the package's compiled
(numba) kernel and a plain transcription of Appendix B.1's loop, it times a JAX
``associative_scan`` formulation (the recursion composes maps ``x -> A + B max(x, C)``), the
kernel the package selects on accelerators, to show why it uses numba on CPU.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from superb.core.augment import paper_relabel_loop, relabel
from superb.core.returns import backward_induction
from superb.data import Trajectories


def make_dataset(steps: int, episode_length: int, seed: int = 0) -> Trajectories:
    rng = np.random.default_rng(seed)
    lengths = np.full(steps // episode_length, episode_length)
    ends = np.cumsum(lengths) - 1
    timeouts = np.zeros(steps, dtype=bool)
    timeouts[ends] = True
    return Trajectories.from_arrays(
        observations=np.zeros((steps, 1), dtype=np.float32),
        actions=np.zeros(steps, dtype=np.float32),
        rewards=-(rng.random(steps) < 0.99).astype(np.float64),
        timeouts=timeouts,
    )


def time_best(fn, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def naive(data: Trajectories, suffix: np.ndarray, gamma: float) -> np.ndarray:
    out: list[float] = []
    for lo, hi in zip(data.episode_starts[:-1], data.episode_starts[1:], strict=True):
        out.extend(paper_relabel_loop(data.rewards[lo:hi], suffix[lo:hi], gamma))
    return np.array(out)


def jax_scan_relabel():
    """The package's associative-scan kernel (the default on accelerators), as ``relabel``
    calls it for the paper rule (tails 0)."""

    def run(rewards, next_proposals, is_last, gamma):
        tails = np.zeros_like(rewards)
        return backward_induction(
            rewards, next_proposals, is_last, tails, gamma, kernel="associative"
        )

    return run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=1_000_000)
    parser.add_argument(
        "--naive-steps",
        type=int,
        default=200_000,
        help="steps for the slow Python loop (scaled to 1M)",
    )
    args = parser.parse_args()
    gamma = 0.997
    scale = 1_000_000 / args.steps
    print(
        f"relabel kernel benchmark: {args.steps:,} transitions, gamma {gamma}, "
        "seconds per 1M transitions (best of 5; naive: best of 2)\n"
    )
    print(
        "| layout | numba kernel (first call, incl. compile) | numba kernel | JAX assoc. scan "
        "| paper Python loop | speed-up vs loop |"
    )
    print("|---|---|---|---|---|---|")
    jax_run = jax_scan_relabel()
    for name, episode_length in (
        ("stitch, 200-step episodes", 200),
        ("navigate, 1000-step episodes", 1000),
    ):
        data = make_dataset(args.steps, episode_length)
        rng = np.random.default_rng(1)
        suffix = rng.normal(-100, 30, size=data.num_steps)
        nxt = np.empty(data.num_steps)
        nxt[:-1] = suffix[1:]
        nxt[-1] = 0.0
        start = time.perf_counter()
        labels = relabel(data, nxt, gamma, rule="paper")
        first = time.perf_counter() - start
        kernel = time_best(lambda: relabel(data, nxt, gamma, rule="paper"), 5)  # noqa: B023
        jax_out = np.asarray(jax_run(data.rewards, nxt, data.is_last, gamma))
        np.testing.assert_allclose(jax_out, labels, rtol=1e-9, atol=1e-9)
        jax_time = time_best(lambda: jax_run(data.rewards, nxt, data.is_last, gamma), 5)  # noqa: B023
        small = make_dataset(args.naive_steps, episode_length)
        small_suffix = suffix[: small.num_steps]
        reference = naive(small, small_suffix, gamma)
        small_nxt = np.append(small_suffix[1:], 0.0)
        np.testing.assert_array_equal(relabel(small, small_nxt, gamma, rule="paper"), reference)
        loop = time_best(lambda: naive(small, small_suffix, gamma), 2) * (  # noqa: B023
            1_000_000 / args.naive_steps
        )
        print(
            f"| {name} | {first * scale:.3f} | {kernel * scale:.4f} | {jax_time * scale:.4f} "
            f"| {loop:.2f} | {loop / (kernel * scale):.0f}x |"
        )
    print("\nAll three agree: numba bit for bit with the loop, JAX within 1e-9.")


if __name__ == "__main__":
    main()
