"""``superb augment``: a dataset in, the same dataset with SUPERB return labels out."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from superb.errors import SuperbError

__all__ = ["augment_dataset"]


def augment_dataset(
    source: str,
    target: Path,
    *,
    iterations: int,
    preset: str = "quick",
    overrides: list[str] | None = None,
    size: int | None = None,
    data_seed: int = 0,
    seed: int = 0,
    progress: bool = True,
) -> dict[str, Any]:
    """Run ``iterations`` SUPERB iterations on ``source`` and write ``target``.

    The output holds every field of the input plus per-step ``returns_to_go`` (the labels
    after the last iteration; ``infos/returns_to_go`` in Minari) and ``monte_carlo_returns``,
    and the config used as metadata. Labels are in the transformed-reward scale the config
    names (e.g. ``r - 1``), discounted by its gamma.
    """
    from superb.data.io import write_dataset
    from superb.envs import datasets
    from superb.pipeline.checks import check_time_limit, resolve_labels
    from superb.pipeline.config import apply_overrides, config_to_dict, get_preset
    from superb.pipeline.stages import configured_superb

    if iterations < 1:
        raise SuperbError(f"--iterations must be >= 1, got {iterations}")
    if seed < 0 or data_seed < 0:
        raise SuperbError(f"--seed and --data-seed must be >= 0, got {seed} and {data_seed}")
    if Path(target).exists():
        raise SuperbError(f"{target} exists; choose another output or remove it")
    config = apply_overrides(get_preset(preset), overrides or [])
    data, spec = datasets.load(source, size=size, seed=data_seed, progress=progress)
    setup = resolve_labels(config, spec, data)
    check_time_limit(config.qrn, spec, data)
    result = configured_superb(
        data, setup, config, iterations, seed, train_final_model=False, progress=progress
    )
    minari = Path(target).suffix.lower() not in (".hdf5", ".h5", ".npz")
    prefix = "infos/" if minari else ""
    extras = dict(data.extras)
    extras[f"{prefix}returns_to_go"] = result.labels[-1]
    extras[f"{prefix}monte_carlo_returns"] = result.labels[0]
    metadata = {
        "superb": json.dumps(
            {
                "iterations": iterations,
                "preset": preset,
                "config": config_to_dict(config),
                "gamma": setup.gamma,
                "reward_transform": setup.reward_transform,
                "end_rule": setup.end_rule,
                "floor": setup.floor,
                "seed": seed,
                "source": source,
                "label_statistics": list(result.statistics),
            },
            sort_keys=True,
        )
    }
    from dataclasses import replace

    augmented = replace(data, extras=extras, metadata={**data.metadata, **metadata})
    fmt = write_dataset(target, augmented)
    gain = result.labels[-1] - result.labels[0]
    return {
        "format": fmt,
        "steps": data.num_steps,
        "iterations": iterations,
        "mean Monte-Carlo label": float(result.labels[0].mean()),
        "mean augmented label": float(result.labels[-1].mean()),
        "steps whose label rose": f"{100 * float(np.mean(gain > 1e-9)):.1f}%",
    }
