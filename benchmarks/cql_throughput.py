"""CQL training throughput: updates per second, the extrapolated time of 1M updates, and the
matmul rate achieved against the machine's FP32 GEMM rate for the same shapes.

Usage: ``.venv/bin/python benchmarks/cql_throughput.py [--quick] [--preset NAME]``

Times the real trainer's jitted chunk (``chunk`` updates inside one ``lax.scan``) at a
preset's sizes (default ``paper``: CORL's AntMaze networks, actor 3 x 256, twin critics
5 x 256, batch 256, 10 sampled actions per source for the penalty, max-target backup over 10
actions) on random data shaped like AntMaze (obs 29, action 8) and like pointmaze (obs 2,
action 2). The first call compiles and is reported apart; each figure after it is the best of
``repeats`` timed calls (the machine may be shared with other jobs).

FLOPs per update count the matmuls only (``2 m k n`` for each ``(m x k) @ (k x n)``; biases,
activations and Adam are not counted), with ``B`` the batch, ``n`` the penalty's samples per
source and ``n_b`` the backup's samples:

- the actor at ``s`` and ``s'`` without gradient: forward on ``2 B`` rows;
- the target critics at ``(s', a'_k)``: forward on ``B n_b`` rows, both critics;
- the critic loss: both critics at ``B (1 + 3 n)`` rows (the data's action, ``n`` uniform,
  ``n`` from ``pi(s)``, ``n`` from ``pi(s')``), forward, weight gradients ``x.T @ dY`` and
  input gradients ``dY @ W.T`` except the first layer's (its input needs none);
- the actor loss: the actor's forward and backward on ``B`` rows (no first-layer input
  gradient) and both critics' forward and input gradients (all layers: the gradient reaches
  the action) on ``B`` rows, without the critics' weight gradients.

GEMM reference: each distinct product timed as a jitted ``jnp.dot`` (best of a few calls,
measured between the training chunks), rated as total FLOPs over total time with each
product weighted by how often one update runs it.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import time
from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from superb.agents.cql import (
    PRESETS,
    CQLConfig,
    _penalty_settings,
    _program,
    _train_chunk,
    cql_preset,
    create,
)
from throughput import GemmTimer  # the script's folder is on sys.path

SHAPES: tuple[tuple[str, int, int], ...] = (("antmaze", 29, 8), ("pointmaze", 2, 2))
PAPER_STEPS = 1_000_000
Product = tuple[int, int, int]  # (m, k, n): (m x k) @ (k x n)


# ----------------------------------------------------------------------------- FLOP counts


def _layers(inputs: int, hidden: Sequence[int], out: int) -> list[tuple[int, int]]:
    return list(itertools.pairwise((inputs, *hidden, out)))


def _forward(layers: list[tuple[int, int]], rows: int) -> list[Product]:
    return [(rows, i, o) for i, o in layers]


def _backward(
    layers: list[tuple[int, int]], rows: int, *, weights: bool, first_input: bool
) -> list[Product]:
    """Weight gradients ``(in, rows, out)`` and input gradients ``(rows, out, in)``."""
    products: list[Product] = []
    for index, (i, o) in enumerate(layers):
        if weights:
            products.append((i, rows, o))
        if index > 0 or first_input:
            products.append((rows, o, i))
    return products


def update_products(config: CQLConfig, obs_dim: int, act_dim: int) -> list[Product]:
    """Every matmul of one CQL update, with repetition (see the module docstring)."""
    b, n = config.batch_size, config.cql_n_actions
    n_backup = config.backup_n_actions if config.backup == "max" else 1
    actor = _layers(obs_dim, config.actor_hidden, 2 * act_dim)
    critic = _layers(obs_dim + act_dim, config.critic_hidden, 1)
    rows = b * (1 + 3 * n)
    one_critic = (
        _forward(critic, b * n_backup)  # target
        + _forward(critic, rows)  # critic loss
        + _backward(critic, rows, weights=True, first_input=False)
        + _forward(critic, b)  # in the actor loss
        + _backward(critic, b, weights=False, first_input=True)
    )
    return (
        _forward(actor, 2 * b)
        + _forward(actor, b)
        + _backward(actor, b, weights=True, first_input=False)
        + 2 * one_critic
    )


def flops_of(products: Sequence[Product]) -> int:
    return sum(2 * m * k * n for m, k, n in products)


def weighted_gemm_gflops(timer: GemmTimer, products: Sequence[Product]) -> float:
    """The GEMM rate of one update's products: their FLOPs over their best times, each
    product counted as often as the update runs it."""
    seconds = sum(timer.best[p] for p in products)
    return flops_of(products) / seconds / 1e9


# ----------------------------------------------------------------------------- timing


def _random_data(n: int, obs_dim: int, act_dim: int) -> dict[str, jax.Array]:
    rng = np.random.default_rng(0)
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return {
        "observations": f32(rng.standard_normal((n, obs_dim))),
        "actions": f32(rng.uniform(-1, 1, (n, act_dim))),
        "rewards": f32(rng.choice([-5.0, 5.0], n, p=[0.99, 0.01])),
        "next_observations": f32(rng.standard_normal((n, obs_dim))),
        "masks": f32(rng.random(n) > 0.01),
    }


def cql_throughput(
    config: CQLConfig,
    obs_dim: int,
    act_dim: int,
    chunk: int,
    repeats: int,
    gemm_repeats: int,
    n: int = 100_000,
) -> dict[str, float]:
    """Compile time, best chunk time, updates/s and GFLOP/s of ``_train_chunk``, and the GEMM
    rate of the same products (timed once before each chunk)."""
    program, settings = _program(config), _penalty_settings(config)
    data = _random_data(n, obs_dim, act_dim)
    key = jax.random.key(0)
    state: dict[str, Any] = {"train": create(config, key, obs_dim, act_dim), "t": 0}
    products = update_products(config, obs_dim, act_dim)
    timer = GemmTimer(products, gemm_repeats)

    def run() -> float:
        start = time.perf_counter()
        # the train state is donated: keep the returned one for the next call
        new, info = _train_chunk(
            state["train"],
            data,
            key,
            jnp.asarray(state["t"], jnp.int32),
            settings,
            config=program,
            length=chunk,
        )
        jax.block_until_ready((new, info))
        state.update(train=new, t=state["t"] + chunk)
        return time.perf_counter() - start

    first = run()
    best = float("inf")
    for _ in range(repeats):
        timer.measure()
        best = min(best, run())
    rate = chunk / best
    flops = flops_of(products)
    return {
        "first_call_s": first,
        "compile_s_approx": max(first - best, 0.0),
        "best_chunk_s": best,
        "updates_per_s": rate,
        "extrapolated_1M_s": PAPER_STEPS / rate,
        "gflop_per_update": flops / 1e9,
        "gflops": flops * rate / 1e9,
        "gemm_gflops": weighted_gemm_gflops(timer, products),
    }


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a few hundred updates only")
    parser.add_argument("--preset", choices=PRESETS, default="paper", help="network sizes")
    args = parser.parse_args(argv)
    chunk, repeats, gemm_repeats = (50, 2, 2) if args.quick else (500, 3, 3)
    config = cql_preset(args.preset)
    if config.discount is None:
        config = CQLConfig(**{**config.to_json(), "discount": 0.99})
    print(
        json.dumps(
            {
                "machine": platform.processor() or platform.machine(),
                "cpus": os.cpu_count(),
                "jax": jax.__version__,
                "backend": jax.default_backend(),
                "device": str(jax.devices()[0]),
                "preset": args.preset,
                "batch_size": config.batch_size,
                "actor_hidden": list(config.actor_hidden),
                "critic_hidden": list(config.critic_hidden),
                "cql_n_actions": config.cql_n_actions,
                "backup": config.backup,
                "chunk": chunk,
                "repeats": repeats,
            }
        )
    )
    print(
        f"{'shape':<10} {'obs':>4} {'act':>4} {'compile s':>10} {'updates/s':>10} "
        f"{'1M steps':>10} {'GFLOP/upd':>10} {'GFLOP/s':>9} {'GEMM GF/s':>10} {'of GEMM':>8}"
    )
    for name, obs_dim, act_dim in SHAPES:
        r = cql_throughput(config, obs_dim, act_dim, chunk, repeats, gemm_repeats)
        hours = r["extrapolated_1M_s"] / 3600
        print(
            f"{name:<10} {obs_dim:>4} {act_dim:>4} {r['compile_s_approx']:>10.1f} "
            f"{r['updates_per_s']:>10.1f} {hours:>9.1f}h {r['gflop_per_update']:>10.2f} "
            f"{r['gflops']:>9.1f} {r['gemm_gflops']:>10.1f} "
            f"{r['gflops'] / r['gemm_gflops']:>8.0%}",
            flush=True,
        )
    if args.quick:
        print(f"(--quick: {chunk * (repeats + 1)} updates per shape, figures are rough)")


if __name__ == "__main__":
    main()
