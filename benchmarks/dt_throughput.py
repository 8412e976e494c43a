"""Decision Transformer training throughput against the machine's FP32 GEMM rate.

Usage: ``.venv/bin/python benchmarks/dt_throughput.py [--quick]``

Times the real trainer's jitted chunk (``superb.agents.dt._train_chunk``: ``chunk`` updates in
one ``lax.scan``, windows gathered inside it, dropout on) on random data shaped like AntMaze
(obs 29, action 8), for the ``quick`` preset and for CORL's AntMaze size (128 wide, 3 layers,
1 head, K = 20, batch 64). The first call compiles and is reported apart; each figure after it
is the best of ``repeats`` timed calls (the machine may be shared with other jobs).

Definitions.

* A *sample* is one training window of ``K`` steps (``3K`` tokens); an update processes
  ``batch`` samples.
* FLOPs per sample (forward): the matmuls only, ``2 * K * d * (1 + obs + act)`` for the three
  token embeddings, per layer ``24 * T * d^2`` for the q/k/v, output and 4x MLP projections
  of the ``T = 3K`` tokens and ``4 * T^2 * d`` for the attention scores and the weighted sum
  (the full ``T x T`` square, as computed; the causal mask does not skip work), and
  ``2 * K * d * act`` for the action head. Training counts 3x the forward (the backward pass
  costs about twice the forward). LayerNorms, softmax, GELU, dropout and AdamW are not counted.
* GEMM reference: the same machine's FP32 rate on the products one layer runs, at the
  training batch: ``(batch*T x d) @ (d x 3d)``, ``(d x d)``, ``(d x 4d)``, ``(4d x d)`` as
  jitted ``jnp.dot``, and the attention's ``(batch*heads) x (T x dh) @ (dh x T)`` and
  ``(T x T) @ (T x dh)`` as ``jnp.matmul``; rated as their total FLOPs over their total time.

``--quick`` times a few dozen updates (chunks of 20, best of 2).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from superb.agents.dt import DTConfig, _compiled_config, _train_chunk, create, dt_preset

OBS_DIM, ACT_DIM = 29, 8  # AntMaze
SETTINGS: tuple[tuple[str, DTConfig], ...] = (
    ("quick", dt_preset("quick")),
    ("corl-antmaze", dt_preset("paper-antmaze")),
)
Product = tuple[int, ...]  # (m, k, n) or (batch, m, k, n)


# ----------------------------------------------------------------------------- FLOP counts


def forward_flops_per_sample(config: DTConfig, obs_dim: int, act_dim: int) -> int:
    """Matmul FLOPs of one window's forward pass (see the module docstring)."""
    k, d = config.context, config.embed_dim
    tokens = 3 * k
    embed = 2 * k * d * (1 + obs_dim + act_dim)
    layer = 24 * tokens * d * d + 4 * tokens * tokens * d
    head = 2 * k * d * act_dim
    return embed + config.num_layers * layer + head


def layer_products(config: DTConfig) -> list[Product]:
    """The matmuls of one transformer layer at the training batch."""
    d, heads = config.embed_dim, config.num_heads
    tokens, rows = 3 * config.context, config.batch_size * 3 * config.context
    size = d // heads
    return [
        (rows, d, 3 * d),
        (rows, d, d),
        (rows, d, 4 * d),
        (rows, 4 * d, d),
        (config.batch_size * heads, tokens, size, tokens),
        (config.batch_size * heads, tokens, tokens, size),
    ]


# ----------------------------------------------------------------------------- timing


def best_time(fn: Callable[[], Any], repeats: int) -> float:
    """Best wall time of ``fn()``, which must block until its result is ready."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def gemm_gflops(products: Sequence[Product], repeats: int) -> float:
    """FP32 rate of the products: total FLOPs over total best time (each compiled first)."""
    rng = np.random.default_rng(0)
    flops, seconds = 0, 0.0
    for product in products:
        *b, m, k, n = product
        a = jnp.asarray(rng.normal(size=(*b, m, k)).astype(np.float32))
        w = jnp.asarray(rng.normal(size=(*b, k, n)).astype(np.float32))
        op = jax.jit(jnp.matmul if b else jnp.dot)
        op(a, w).block_until_ready()
        seconds += best_time(lambda op=op, a=a, w=w: op(a, w).block_until_ready(), repeats)
        flops += 2 * m * k * n * (b[0] if b else 1)
    return flops / seconds / 1e9


def _random_data(n: int, obs_dim: int, act_dim: int, episode: int = 1000) -> dict[str, Any]:
    """Per-step arrays as ``train_dt`` prepares them, episodes of ``episode`` steps."""
    rng = np.random.default_rng(0)
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return {
        "returns": f32(rng.uniform(0, 1, n)),
        "observations": f32(rng.standard_normal((n, obs_dim))),
        "actions": f32(rng.uniform(-1, 1, (n, act_dim))),
        "episode_start": jnp.asarray((np.arange(n) // episode) * episode),
    }


def dt_throughput(config: DTConfig, chunk: int, repeats: int, n: int = 100_000) -> dict[str, float]:
    """Compile time, updates/s, samples/s and GFLOP/s of ``_train_chunk`` at ``config``."""
    compiled = _compiled_config(config)
    data = _random_data(n, OBS_DIM, ACT_DIM)
    key = jax.random.key(0)
    state: dict[str, Any] = {"train": create(compiled, key, OBS_DIM, ACT_DIM), "t": 0}

    def run() -> None:
        # the train state is donated: keep the returned buffers for the next call
        train, info = _train_chunk(
            state["train"],
            data,
            key,
            jnp.asarray(state["t"], jnp.int32),
            config=compiled,
            length=chunk,
        )
        jax.block_until_ready((train, info))
        state.update(train=train, t=state["t"] + chunk)

    start = time.perf_counter()
    run()
    first = time.perf_counter() - start
    best = best_time(run, repeats)
    updates = chunk / best
    samples = updates * config.batch_size
    flops = 3 * forward_flops_per_sample(config, OBS_DIM, ACT_DIM)
    return {
        "compile_s_approx": max(first - best, 0.0),
        "updates_per_s": updates,
        "samples_per_s": samples,
        "gflops": samples * flops / 1e9,
        "train_flops_per_sample": flops,
    }


# ----------------------------------------------------------------------------- report


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a few dozen updates per setting")
    args = parser.parse_args(argv)
    chunk, repeats, gemm_repeats = (20, 2, 3) if args.quick else (200, 3, 5)
    print(
        json.dumps(
            {
                "machine": platform.processor() or platform.machine(),
                "cpus": os.cpu_count(),
                "jax": jax.__version__,
                "backend": jax.default_backend(),
                "obs": OBS_DIM,
                "act": ACT_DIM,
                "chunk": chunk,
                "repeats": repeats,
            }
        )
    )
    header = (
        f"{'setting':<13} {'d':>4} {'L':>2} {'K':>3} {'batch':>5} {'compile s':>9} "
        f"{'updates/s':>9} {'samples/s':>9} {'GFLOP/s':>8} {'GEMM':>7} {'of GEMM':>7}"
    )
    print(header)
    print("-" * len(header))
    for name, config in SETTINGS:
        result = dt_throughput(config, chunk, repeats)
        gemm = gemm_gflops(layer_products(config), gemm_repeats)
        print(
            f"{name:<13} {config.embed_dim:>4} {config.num_layers:>2} {config.context:>3} "
            f"{config.batch_size:>5} {result['compile_s_approx']:>9.1f} "
            f"{result['updates_per_s']:>9.1f} {result['samples_per_s']:>9.0f} "
            f"{result['gflops']:>8.1f} {gemm:>7.1f} {100 * result['gflops'] / gemm:>6.1f}%"
        )
    print("sample = one K-step window; GFLOP/s = 3 x forward matmul FLOPs; GEMM = FP32 rate")
    print("of one layer's products at the training batch (see the module docstring)")


if __name__ == "__main__":
    main()
