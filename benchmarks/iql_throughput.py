"""IQL training throughput on CPU: updates per second and the extrapolated time of 1M updates.

Usage: ``.venv/bin/python benchmarks/iql_throughput.py [--quick]``

Times the real trainer's jitted chunk (``chunk`` updates inside one ``lax.scan``, the paper's
networks: actor, twin critic and value of 2 x 256, batch 256) on random data shaped like
AntMaze (obs 29, action 8) and like pointmaze (obs 2, action 2). The first call compiles and
is reported apart; each figure after it is the best of ``repeats`` timed calls (the machine
may be shared with other jobs, so the best is the least disturbed). ``--quick`` times fewer
and shorter chunks.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from superb.agents.iql import IQLConfig, _init_opt_states, _init_params, _train_chunk

SHAPES: tuple[tuple[str, int, int], ...] = (("antmaze", 29, 8), ("pointmaze", 2, 2))
PAPER_STEPS = 1_000_000


def _random_data(n: int, obs_dim: int, act_dim: int) -> dict[str, jax.Array]:
    rng = np.random.default_rng(0)
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return {
        "observations": f32(rng.standard_normal((n, obs_dim))),
        "actions": f32(rng.uniform(-1, 1, (n, act_dim))),
        "rewards": f32(rng.uniform(-1, 0, n)),
        "next_observations": f32(rng.standard_normal((n, obs_dim))),
        "masks": f32(rng.random(n) > 0.01),
    }


def iql_throughput(
    obs_dim: int, act_dim: int, chunk: int, repeats: int, n: int = 100_000
) -> dict[str, float]:
    """Compile time, best chunk time and updates/s of ``_train_chunk`` at the paper's sizes."""
    config = IQLConfig(steps=PAPER_STEPS, chunk_steps=chunk)
    data = _random_data(n, obs_dim, act_dim)
    key = jax.random.key(0)
    params = _init_params(config, key, obs_dim, act_dim)
    state: dict[str, Any] = {"params": params, "opt": _init_opt_states(config, params), "t": 0}

    def run() -> float:
        start = time.perf_counter()
        # params and opt states are donated: keep the returned buffers for the next call
        p, o, info = _train_chunk(
            state["params"],
            state["opt"],
            data,
            key,
            jnp.asarray(state["t"], jnp.int32),
            config=config,
            length=chunk,
        )
        jax.block_until_ready((p, o, info))
        state.update(params=p, opt=o, t=state["t"] + chunk)
        return time.perf_counter() - start

    first = run()
    best = min(run() for _ in range(repeats))
    rate = chunk / best
    return {
        "first_call_s": first,
        "compile_s_approx": max(first - best, 0.0),
        "best_chunk_s": best,
        "updates_per_s": rate,
        "extrapolated_1M_s": PAPER_STEPS / rate,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer, shorter timed chunks")
    args = parser.parse_args()
    chunk, repeats = (500, 2) if args.quick else (2000, 3)
    print(
        json.dumps(
            {
                "machine": platform.processor() or platform.machine(),
                "cpus": os.cpu_count(),
                "jax": jax.__version__,
                "backend": jax.default_backend(),
                "batch_size": 256,
                "hidden": [256, 256],
                "chunk": chunk,
                "repeats": repeats,
            }
        )
    )
    print(
        f"{'shape':<10} {'obs':>4} {'act':>4} {'compile s':>10} {'updates/s':>10} {'1M steps':>10}"
    )
    for name, obs_dim, act_dim in SHAPES:
        result = iql_throughput(obs_dim, act_dim, chunk, repeats)
        hours = result["extrapolated_1M_s"] / 3600
        print(
            f"{name:<10} {obs_dim:>4} {act_dim:>4} {result['compile_s_approx']:>10.1f} "
            f"{result['updates_per_s']:>10.0f} {hours:>9.2f}h"
        )


if __name__ == "__main__":
    main()
