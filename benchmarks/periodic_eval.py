#!/usr/bin/env python
"""What periodic evaluation costs besides the episodes: the policy's act() compiled per call.

Usage: ``.venv/bin/python benchmarks/periodic_eval.py``

Trains the quick preset's 2 x 256 policy for 10 epochs on 50k random steps and, after every
epoch (as ``superb run --eval-every 1`` does), times one act() on 20 states once the epoch's
own computation has finished. Before 2026-12-15 the model carried its growing loss history as
a pytree leaf, so every evaluation compiled act() again (0.11 s a call on the 2-core machine);
now it compiles once. Prints the first call, the mean of the later calls and how many
compiled versions act() holds at the end.
"""

from __future__ import annotations

import time

import jax
import numpy as np

from superb.agents import rvs


def main() -> None:
    rng = np.random.default_rng(0)
    n = 50_000
    s, a, g = rng.normal(size=(n, 2)), rng.uniform(-1, 1, (n, 2)), rng.normal(size=n)
    times: list[float] = []

    def on_epoch(epoch: int, model: rvs.PolicyModel) -> None:
        jax.block_until_ready(model.params)  # the epoch is done: time act() alone
        start = time.perf_counter()
        rvs.act(model, s[:20], g[:20])
        times.append(time.perf_counter() - start)

    rvs._act.clear_cache()
    config = rvs.PolicyConfig(hidden=(256, 256), epochs=10, batch_size=1024)
    rvs.train_policy(s, a, g, config, 0, on_epoch=on_epoch, every=1)
    print(f"act() after each of 10 epochs: first {times[0]:.3f} s (compiles), later calls "
          f"{np.mean(times[1:]) * 1e3:.2f} ms on average; compiled versions: "
          f"{rvs._act._cache_size()}")  # fmt: skip


if __name__ == "__main__":
    main()
