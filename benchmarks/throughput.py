"""Throughput of the QRN ensemble against the machine's FP32 GEMM rate.

Usage: ``.venv/bin/python benchmarks/throughput.py [--quick]``

Definitions.

* A *sample* is one (state, label) pair seen by one ensemble member: one training step of the
  5-member ensemble at batch 1024 processes 5 x 1024 samples.
* FLOPs per sample: the matmul work of forward and backward, ``6 * sum(in * out) -
  2 * in_0 * out_0``: ``2 in out`` for each forward ``x @ W``, ``2 in out`` for each weight
  gradient ``x.T @ dY`` and ``2 in out`` for each input gradient ``dY @ W.T`` except the first
  layer's (the input needs no gradient, and XLA does not compute it). Biases, ReLU, the loss
  and AdamW are not counted (memory-bound, not FLOP-bound), so the achieved figure is the
  matmul work done per second of real training.
* GEMM reference: the same machine's FP32 rate for exactly those layer shapes at the same
  batch, each timed as a jitted ``jnp.dot``:
  ``forward``: each ``(batch x in) @ (in x out)``;
  ``fwd+bwd``: all products of each layer's forward and backward pass (the shapes training
  runs: ``x @ W``, ``x.T @ dY``, ``dY @ W.T``);
  ``ensemble-batched``: the forward products batched over the members,
  ``(members, batch, in) @ (members, in, out)`` with ``jnp.matmul``, which is what the vmapped
  ensemble actually executes.
  A set of shapes is rated as total FLOPs over total time (weighted by where the time goes).

Timing on a shared machine. The development machine is a 2-core VM shared with other jobs,
and its speed varies by 2-3x from minute to minute. So GEMM and training are measured in
interleaved rounds (all GEMM products, then a few short training epochs, and again), each
figure is the best over the rounds, and the ratio is also given per round (median), from
measurements taken a second apart. Under load the short GEMM calls still catch quiet
moments that a whole epoch cannot, so the ratios are only meaningful on an idle machine
(compare the rounds' spread; ``uptime`` before a run helps).
"""

from __future__ import annotations

import argparse
import itertools
import os
import platform
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from superb.core import qrn
from superb.core.qrn import QRNConfig

Shape = tuple[int, int]
Product = tuple[int, ...]  # (m, k, n) or (batch, m, k, n)


@dataclass(frozen=True)
class Setting:
    """What to measure: the paper's AntMaze QRN by default."""

    config: QRNConfig = field(default_factory=QRNConfig)
    obs_dim: int = 29
    train_steps: int = 4  # minibatches per timed epoch
    train_repeats: int = 3  # epochs per round (best of)
    rounds: int = 6
    gemm_repeats: int = 5  # per product per round
    propose_states: int = 1_000_000


PAPER = Setting()
QUICK = Setting(
    config=QRNConfig(members=2, hidden=(128, 128), predict_batch_size=16384),
    train_steps=8,
    train_repeats=2,
    rounds=3,
    gemm_repeats=3,
    propose_states=50_000,
)


# ----------------------------------------------------------------------------- FLOP counts


def layer_shapes(obs_dim: int, config: QRNConfig) -> list[Shape]:
    return list(itertools.pairwise((obs_dim, *config.hidden, config.num_quantiles)))


def train_flops_per_sample(shapes: Sequence[Shape]) -> int:
    """Forward + backward matmul FLOPs for one sample in one member (see module docstring)."""
    first_in, first_out = shapes[0]
    return 6 * sum(i * o for i, o in shapes) - 2 * first_in * first_out


def forward_flops_per_state(shapes: Sequence[Shape], members: int) -> int:
    return 2 * sum(i * o for i, o in shapes) * members


# ----------------------------------------------------------------------------- timing


def best_time(fn: Callable[[], Any], repeats: int) -> float:
    """Best wall time of ``fn()``, which must block until its result is ready."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def gemm_products(
    shapes: Sequence[Shape], batch: int, *, backward: bool = False, members: int = 0
) -> list[Product]:
    """The matmuls of the layer shapes: forward ``(batch, in, out)``; with ``backward`` also
    ``(in, batch, out)`` and (not for the first layer) ``(batch, out, in)``; with ``members``
    the forward products batched over members."""
    products: list[Product] = []
    for index, (i, o) in enumerate(shapes):
        products.append((members, batch, i, o) if members else (batch, i, o))
        if backward:
            products.append((i, batch, o))
            if index > 0:
                products.append((batch, o, i))
    return products


def _product_label(product: Product) -> str:
    *b, m, k, n = product
    prefix = f"{b[0]} x " if b else ""
    return f"{prefix}({m} x {k}) @ ({k} x {n})"


def _gemm_runner(product: Product) -> tuple[Callable[[], Any], int]:
    """A compiled, blocking call of one product and its FLOPs."""
    *b, m, k, n = product
    rng = np.random.default_rng(0)
    a = jnp.asarray(rng.normal(size=(*b, m, k)).astype(np.float32))
    w = jnp.asarray(rng.normal(size=(*b, k, n)).astype(np.float32))
    op = jax.jit(jnp.matmul if b else jnp.dot)
    op(a, w).block_until_ready()
    return (lambda: op(a, w).block_until_ready()), 2 * m * k * n * (b[0] if b else 1)


class GemmTimer:
    """Times a set of products (each once per round, best of ``repeats`` calls) and rates any
    subset as total FLOPs over total time, for one round or for the best times so far."""

    def __init__(self, products: Sequence[Product], repeats: int) -> None:
        self.products = list(dict.fromkeys(products))  # unique, in order
        self.repeats = repeats
        self.runners = {p: _gemm_runner(p) for p in self.products}
        self.best = dict.fromkeys(self.products, float("inf"))

    def measure(self) -> dict[Product, float]:
        """One round: seconds per product (and update the best times)."""
        times = {p: best_time(run, self.repeats) for p, (run, _) in self.runners.items()}
        for p, t in times.items():
            self.best[p] = min(self.best[p], t)
        return times

    def gflops(
        self, products: Sequence[Product], times: dict[Product, float] | None = None
    ) -> float:
        times = times or self.best
        flops = sum(self.runners[p][1] for p in products)
        return flops / sum(times[p] for p in products) / 1e9

    def rows(self) -> list[tuple[str, float]]:
        return [(_product_label(p), self.gflops([p])) for p in self.products]


def train_runner(setting: Setting) -> tuple[Callable[[], Any], int]:
    """A compiled call of the real trainer's jitted epoch (``superb.core.qrn._train_epoch``) and
    the member-samples it processes."""
    config = setting.config
    batch, steps = config.batch_size, setting.train_steps
    n = batch * steps
    rng = np.random.default_rng(0)
    x = jnp.asarray(rng.normal(size=(n, setting.obs_dim)).astype(np.float32))
    y = jnp.asarray(rng.normal(size=n).astype(np.float32))
    state = {"params": qrn.init_params(jax.random.key(0), setting.obs_dim, config)}
    state["opt"] = jax.vmap(qrn._optimizer(config).init)(state["params"])
    key = jax.random.key(1)
    bounds = qrn.normalised_bounds(config, 0.0, 1.0)

    def epoch() -> None:
        params, opt, losses = qrn._train_epoch(
            state["params"], state["opt"], key, x, y, bounds,
            config=config, batch_size=batch, num_batches=steps,
        )  # fmt: skip
        losses.block_until_ready()
        state["params"], state["opt"] = params, opt  # the old buffers were donated

    epoch()  # compile
    return epoch, config.members * n


def qrn_throughput(
    setting: Setting, timer: GemmTimer | None = None, references: Sequence[Sequence[Product]] = ()
) -> dict[str, Any]:
    """Training samples/s and GFLOP/s, best over rounds. With ``timer``, each round first times
    the GEMM products and then one training epoch; ``round_ratios[i]`` lists the training rate
    over reference ``i``'s rate in the same round."""
    run, samples = train_runner(setting)
    flops = train_flops_per_sample(layer_shapes(setting.obs_dim, setting.config))
    best = float("inf")
    ratios: list[list[float]] = [[] for _ in references]
    for _ in range(setting.rounds):
        times = timer.measure() if timer is not None else {}
        t = best_time(run, setting.train_repeats)
        best = min(best, t)
        for per_round, products in zip(ratios, references, strict=True):
            per_round.append(samples * flops / t / 1e9 / timer.gflops(products, times))
    samples_per_s = samples / best
    return {
        "seconds_per_step": best / setting.train_steps,
        "samples_per_s": samples_per_s,
        "gflops": samples_per_s * flops / 1e9,
        "round_ratios": ratios,
    }


def propose_seconds(setting: Setting, seed: int = 0) -> dict[str, float]:
    """Seconds for :func:`superb.core.qrn.propose_labels` on ``propose_states`` random states
    (a randomly initialised paper-size model; the cost does not depend on the weights)."""
    config = setting.config
    rng = np.random.default_rng(seed)
    model = qrn.QRNModel(
        params=qrn.init_params(jax.random.key(seed), setting.obs_dim, config),
        obs_mean=np.zeros(setting.obs_dim),
        obs_std=np.ones(setting.obs_dim),
        target_mean=np.asarray(0.0),
        target_std=np.asarray(1.0),
        config=config,
    )
    chunk = min(config.predict_batch_size, setting.propose_states)
    qrn.propose_labels(model, rng.normal(size=(chunk, setting.obs_dim)))  # compile
    states = rng.normal(size=(setting.propose_states, setting.obs_dim))
    start = time.perf_counter()
    qrn.propose_labels(model, states)
    seconds = time.perf_counter() - start
    flops = forward_flops_per_state(layer_shapes(setting.obs_dim, config), config.members)
    return {
        "seconds": seconds,
        "states_per_s": setting.propose_states / seconds,
        "gflops": setting.propose_states * flops / seconds / 1e9,
    }


# ----------------------------------------------------------------------------- report


def _machine() -> str:
    return f"{platform.machine()}, {os.cpu_count()} CPUs, JAX {jax.__version__}"


def print_table(title: str, rows: Sequence[tuple[str, str]]) -> None:
    width = max(len(name) for name, _ in rows)
    print(f"\n{title}")
    print("-" * (width + 22))
    for name, value in rows:
        print(f"{name:<{width}}  {value:>20}")


def report(setting: Setting) -> None:
    config = setting.config
    shapes = layer_shapes(setting.obs_dim, config)
    flops = train_flops_per_sample(shapes)
    print(f"QRN throughput on {jax.devices()[0].platform.upper()} ({_machine()})")
    widths = " -> ".join(str(w) for w in (setting.obs_dim, *config.hidden, config.num_quantiles))
    print(f"ensemble {config.members} x MLP {widths}, batch {config.batch_size}, float32")
    print("sample = one (state, label) pair for one member")
    print(f"train FLOPs/sample = 6*sum(in*out) - 2*in0*out0 = {flops:,}")

    batch = config.batch_size
    references = {
        "forward": gemm_products(shapes, batch),
        "fwd+bwd": gemm_products(shapes, batch, backward=True),
        "ensemble-batched": gemm_products(shapes, batch, members=config.members),
    }
    timer = GemmTimer(
        [p for products in references.values() for p in products], setting.gemm_repeats
    )
    train = qrn_throughput(setting, timer, list(references.values()))
    print_table(
        f"FP32 GEMM (jitted jnp.dot / jnp.matmul, best of {setting.rounds} rounds"
        f" x {setting.gemm_repeats})",
        [(name, f"{rate:8.1f} GFLOP/s") for name, rate in timer.rows()]
        + [
            (f"layer shapes, {k}", f"{timer.gflops(v):8.1f} GFLOP/s") for k, v in references.items()
        ],
    )
    rows = [
        ("time per step (all members)", f"{train['seconds_per_step'] * 1e3:8.1f} ms"),
        ("samples/s (member-samples)", f"{train['samples_per_s']:10,.0f}"),
        ("pairs/s (whole ensemble)", f"{train['samples_per_s'] / config.members:10,.0f}"),
        ("achieved", f"{train['gflops']:8.1f} GFLOP/s"),
    ]
    for (name, products), ratios in zip(references.items(), train["round_ratios"], strict=True):
        best_ratio = 100 * train["gflops"] / timer.gflops(products)
        median = 100 * statistics.median(ratios)
        rows.append(
            (f"vs GEMM {name}: best/best | round median", f"{best_ratio:5.1f} | {median:5.1f} %")
        )
    print_table(
        f"Training (jitted scan epoch of {setting.train_steps} steps, best of "
        f"{setting.rounds} rounds x {setting.train_repeats})",
        rows,
    )

    before = timer.measure()
    propose = propose_seconds(setting)
    after = timer.measure()
    around = {
        k: (timer.gflops(v, before) + timer.gflops(v, after)) / 2 for k, v in references.items()
    }
    print_table(
        f"Label proposal (propose_labels, chunks of {config.predict_batch_size:,})",
        [
            (f"seconds for {setting.propose_states:,} states", f"{propose['seconds']:8.1f} s"),
            ("states/s", f"{propose['states_per_s']:10,.0f}"),
            ("achieved (forward FLOPs)", f"{propose['gflops']:8.1f} GFLOP/s"),
        ]
        + [
            (
                f"vs GEMM {k} (timed just before/after)",
                f"{100 * propose['gflops'] / around[k]:8.1f} %",
            )
            for k in ("forward", "ensemble-batched")
        ],
    )
    if setting != PAPER:
        print("\n(--quick: small sizes for a smoke run, not the paper-size figures)")


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, a smoke run")
    args = parser.parse_args(argv)
    report(QUICK if args.quick else PAPER)
    import policy_throughput  # the script's folder is on sys.path

    print("\nRvS policy (2 x 1024) training throughput")
    print("-" * 72)
    policy_throughput.report(args.quick)


if __name__ == "__main__":
    main()
