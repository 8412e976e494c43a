"""What a column's training state costs to keep: the size of ``training-<name>.msgpack`` and
the time to save and to read it back, per learner at a preset's sizes.

Usage: ``.venv/bin/python benchmarks/training_state.py [--preset quick-antmaze]``

A run saves each model's training state (parameters, optimiser states, the losses so far)
every ``superb.pipeline.stages.TRAINING_SAVE_EVERY_S`` seconds while it trains, so that a
killed run continues mid-fit. The figures here say what that costs: one save every two
minutes is negligible when it takes a fraction of a second. Shapes are AntMaze's (obs 29,
action 8); the states are freshly initialised (their size does not change in training).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path
from typing import Any

import jax
import numpy as np

from superb.common.resumable import TrainingCheckpoint, _load, _plain, _save
from superb.pipeline.config import PRESETS, get_preset

OBS_DIM, ACT_DIM = 29, 8
HISTORY_ENTRIES = 200  # losses kept so far: e.g. 200 chunks of updates


def _states(preset: str) -> dict[str, tuple[Any, tuple[str, ...]]]:
    """Each learner's fresh training state at the preset's sizes, and its history keys."""
    from superb.agents import cql, dt, iql, rvs
    from superb.core import qrn

    config = get_preset(preset)
    key = jax.random.key(0)
    qrn_params = qrn.init_params(key, OBS_DIM, config.qrn)
    qrn_state = (qrn_params, jax.vmap(qrn._optimizer(config.qrn).init)(qrn_params))
    return {
        "qrn": (qrn_state, ("loss",)),
        "policy": (rvs.create(config.policy, key, OBS_DIM + 1, ACT_DIM), ("loss",)),
        "iql": (iql.create(config.iql, key, OBS_DIM, ACT_DIM), iql.HISTORY_KEYS),
        "cql": (cql.create(config.cql, key, OBS_DIM, ACT_DIM), cql.HISTORY_KEYS),
        "dt": (dt.create(config.dt, key, OBS_DIM, ACT_DIM), dt.HISTORY_KEYS),
    }


def main(argv: list[str] | None = None) -> list[dict[str, Any]]:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="quick-antmaze", choices=sorted(PRESETS))
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as folder:
        for name, (state, keys) in _states(args.preset).items():
            checkpoint = TrainingCheckpoint(Path(folder) / f"{name}.msgpack", {}, every_s=0)
            history = {k: [np.float32(0.0)] * HISTORY_ENTRIES for k in keys}
            history["step"] = list(range(1, HISTORY_ENTRIES + 1))
            save_s, load_s = [], []
            for _ in range(args.repeats):
                start = time.perf_counter()
                _save(checkpoint, state, HISTORY_ENTRIES, history)
                save_s.append(time.perf_counter() - start)
                start = time.perf_counter()
                assert _load(checkpoint, state, keys) is not None
                load_s.append(time.perf_counter() - start)
            parameters = sum(np.size(leaf) for leaf in jax.tree.leaves(_plain(state)))
            rows.append(
                {
                    "learner": name,
                    "arrays_million": round(parameters / 1e6, 3),
                    "file_mb": round(checkpoint.path.stat().st_size / 1e6, 2),
                    "save_s": round(min(save_s), 3),
                    "load_s": round(min(load_s), 3),
                }
            )
    print(f"preset {args.preset}, AntMaze shapes (obs {OBS_DIM}, action {ACT_DIM})")
    print("learner  arrays (M)  file MB  save s  load s")
    for row in rows:
        print(
            f"{row['learner']:<8} {row['arrays_million']:>10} {row['file_mb']:>8}"
            f" {row['save_s']:>7} {row['load_s']:>7}"
        )
    print(json.dumps(rows))
    return rows


if __name__ == "__main__":
    main()
