"""Training throughput of the RvS policy against the machine's FP32 GEMM rate.

Usage: ``.venv/bin/python benchmarks/policy_throughput.py [--quick]``

FLOP count. One training sample costs ``6 * sum(in * out)`` FLOPs in the matmuls of the
MLP: ``2 * in * out`` for the forward ``x @ W`` and twice that for the backward pass
(``dY @ W.T`` for the input gradient and ``x.T @ dY`` for the weight gradient). Biases,
activations, the loss and AdamW are left out (well under 1% at these sizes), so the figure
is the matmul work the trainer does per second.

GEMM reference. The same machine's FP32 rate for exactly those layer shapes at the same
batch: each ``(batch x in) @ (in x out)`` product as a jitted ``jnp.dot`` (the forward
shapes, as a plain GEMM benchmark would time them), and also the three shapes of each layer's
forward and backward products (the shapes training runs). Every figure is the best of
several repeats (the machine may be shared), after a compile/warm-up call.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import time
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from superb.agents.rvs import PolicyConfig, _train_epoch, create


def _layer_shapes(in_dim: int, hidden: tuple[int, ...], act_dim: int) -> list[tuple[int, int]]:
    widths = [in_dim, *hidden, act_dim]
    return list(itertools.pairwise(widths))


def _best_time(fn: Callable[[], Any], repeats: int) -> float:
    """Best wall time of ``fn()`` (which must block until its result is ready)."""
    fn()  # compile and warm up
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def policy_throughput(
    obs_dim: int,
    act_dim: int,
    hidden: tuple[int, ...],
    batch_size: int,
    steps: int,
    repeats: int = 3,
) -> dict[str, float]:
    """Samples/s and GFLOP/s of the real trainer (one jitted epoch of ``steps`` minibatches)."""
    config = PolicyConfig(hidden=tuple(hidden), batch_size=batch_size)
    in_dim = obs_dim + 1  # the return label
    n = batch_size * steps
    rng = np.random.default_rng(0)
    inputs = jnp.asarray(rng.standard_normal((n, in_dim)), jnp.float32)
    actions = jnp.asarray(rng.uniform(-1, 1, (n, act_dim)), jnp.float32)
    key = jax.random.key(0)
    state = {"train": create(config, key, in_dim, act_dim)}

    def epoch() -> None:
        # the train state is donated: keep the returned buffers for the next call
        new, info = _train_epoch(
            state["train"], inputs, actions, key, config=config, batch_size=batch_size, steps=steps
        )
        info["loss"].block_until_ready()
        state["train"] = new

    seconds = _best_time(epoch, repeats)
    flops_per_sample = 6 * sum(i * o for i, o in _layer_shapes(in_dim, hidden, act_dim))
    samples_per_s = n / seconds
    return {
        "batch_size": batch_size,
        "steps": steps,
        "seconds_per_step": seconds / steps,
        "samples_per_s": samples_per_s,
        "flops_per_sample": flops_per_sample,
        "gflops": samples_per_s * flops_per_sample / 1e9,
    }


def _gemm_seconds(m: int, k: int, n: int, repeats: int, inner: int) -> float:
    """Best time of one jitted ``(m x k) @ (k x n)`` FP32 product."""
    rng = np.random.default_rng(1)
    a = jnp.asarray(rng.standard_normal((m, k)), jnp.float32)
    b = jnp.asarray(rng.standard_normal((k, n)), jnp.float32)
    dot = jax.jit(jnp.dot)

    def run() -> None:
        out = None
        for _ in range(inner):
            out = dot(a, b)
        out.block_until_ready()

    return _best_time(run, repeats) / inner


def gemm_reference(
    in_dim: int, hidden: tuple[int, ...], act_dim: int, batch_size: int, repeats: int = 3
) -> dict[str, float]:
    """FP32 GEMM GFLOP/s on the policy's layer shapes (forward-only and forward+backward)."""
    shapes = _layer_shapes(in_dim, hidden, act_dim)
    inner = max(1, 16384 // batch_size)
    forward = backward = 0.0
    for i, o in shapes:
        forward += _gemm_seconds(batch_size, i, o, repeats, inner)
        backward += _gemm_seconds(batch_size, o, i, repeats, inner)  # dY @ W.T
        backward += _gemm_seconds(i, batch_size, o, repeats, inner)  # x.T @ dY
    work = 2 * batch_size * sum(i * o for i, o in shapes)
    return {
        "gemm_forward_gflops": work / forward / 1e9,
        "gemm_train_shapes_gflops": 3 * work / (forward + backward) / 1e9,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps and repeats")
    report(parser.parse_args().quick)


def report(quick: bool) -> None:
    """Print the paper-size policy's throughput at batch 1024 and 16384 against the GEMM."""
    obs_dim, act_dim, hidden = 29, 8, (1024, 1024)  # paper-size AntMaze policy
    runs = [(1024, 4), (16384, 1)] if quick else [(1024, 40), (16384, 4)]
    repeats = 2 if quick else 5
    print(
        f"jax {jax.__version__} on {jax.devices()[0].platform} ({os.cpu_count()} cpus, "
        f"{platform.processor() or platform.machine()}); policy {obs_dim}+1 -> "
        f"{' x '.join(map(str, hidden))} -> {act_dim}, float32; best of {repeats}"
    )
    results = []
    for batch_size, steps in runs:
        train = policy_throughput(obs_dim, act_dim, hidden, batch_size, steps, repeats)
        gemm = gemm_reference(obs_dim + 1, hidden, act_dim, batch_size, repeats)
        row = {
            **train,
            **gemm,
            "ratio_vs_forward_gemm": train["gflops"] / gemm["gemm_forward_gflops"],
            "ratio_vs_train_shapes_gemm": train["gflops"] / gemm["gemm_train_shapes_gflops"],
        }
        results.append(row)
        print(
            f"batch {batch_size:6d}: {row['samples_per_s']:9.0f} samples/s, "
            f"{row['gflops']:6.1f} GFLOP/s; GEMM {row['gemm_forward_gflops']:6.1f} (forward "
            f"shapes) / {row['gemm_train_shapes_gflops']:6.1f} (train shapes) GFLOP/s; ratio "
            f"{row['ratio_vs_forward_gemm']:.0%} / {row['ratio_vs_train_shapes_gemm']:.0%}"
        )
    print(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
