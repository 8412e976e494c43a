"""Seconds per 1M transitions for the SUPERB relabel kernel, against the paper's Python loop.

Run: ``.venv/bin/python benchmarks/relabel.py [--steps N]``. Layouts: OGBench stitch-like
(200-step episodes) and navigate-like (1000-step episodes). Besides the package's compiled
(numba) kernel and a plain transcription of Appendix B.1's loop, it times a JAX
``associative_scan`` formulation (the recursion composes maps ``x -> A + B max(x, C)``), the
alternative for accelerators, to show why the package uses numba on CPU.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from superb.core.augment import paper_relabel_loop, relabel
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
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)

    def combine(later, earlier):
        # Each element (A, B, C) is the map x -> A + B * max(x, C); compose later into earlier.
        a2, b2, c2 = later
        a1, b1, c1 = earlier
        safe_b2 = jnp.where(b2 > 0, b2, 1.0)
        c = jnp.where(b2 > 0, jnp.maximum(c2, (c1 - a2) / safe_b2), -jnp.inf)
        a = jnp.where(b2 > 0, a1 + b1 * a2, a1 + b1 * jnp.maximum(a2, c1))
        return a, b1 * b2, c

    @jax.jit
    def run(rewards, next_proposals, is_last, gamma):
        b = jnp.where(is_last, 0.0, gamma)
        c = jnp.where(is_last, -jnp.inf, next_proposals)
        out, _, _ = jax.lax.associative_scan(combine, (rewards, b, c), reverse=True)
        return out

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
        jax_time = time_best(
            lambda: jax_run(data.rewards, nxt, data.is_last, gamma).block_until_ready(),  # noqa: B023
            5,
        )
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
