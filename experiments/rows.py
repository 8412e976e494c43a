"""Rows for the analysis scripts: one per run directory, from a `superb sweep` folder (its
``trials.jsonl``) or from the ``rows.jsonl`` an earlier runner script wrote.

A row holds, per column, each training seed's success (percent), final distance and training
time, and the label statistics per iteration; ``task`` is the short task name
(``medium-task2``) and ``head`` the sweep setting (``free``/``bounded`` in iterations.toml).
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

__all__ = ["load_rows", "run_row", "short_task"]

LABEL_KEYS = (
    "mean",
    "q95",
    "true_mean_error",
    "true_over_fraction",
    "best_label_near_start",
    "model_estimate_at_start",
    "true_value_at_start",
)


def short_task(dataset: str) -> str:
    """``pointmaze-medium-stitch-singletask-task2`` -> ``medium-task2`` (task 1 by default)."""
    match = re.fullmatch(r"pointmaze-(\w+)-stitch-singletask(?:-task(\d))?", dataset)
    if match is None:
        return dataset
    return f"{match.group(1)}-task{match.group(2) or 1}"


def run_row(run_dir: Path) -> dict[str, Any]:
    """One run directory's row."""
    results = json.loads((run_dir / "results.json").read_text())
    row: dict[str, Any] = {
        "dataset": results["dataset"],
        "task": short_task(results["dataset"]),
        "data_seed": results["dataset_info"].get("seed"),
        "train_seeds": results["seeds"],
        "episodes": results["eval_episodes"],
        "wall_s": round(results["wall_seconds"], 1),
        "run_dir": str(run_dir),
        "columns": {},
        "labels": {},
    }
    for column in results["columns"]:
        row["columns"][column] = [
            {
                "success": 100.0 * float((record["last"] or {}).get("success", math.nan)),
                "dist": float((record["last"] or {}).get("final_distance", math.nan)),
                "seconds": float(record.get("seconds", math.nan)),
            }
            for record in results["records"][column]
        ]
    for seed, stats in results.get("label_statistics", {}).items():
        row["labels"][seed] = [
            {key: float(s[key]) for key in LABEL_KEYS if s.get(key) is not None} for s in stats
        ]
    return row


def load_rows(folder: Path) -> list[dict[str, Any]]:
    """Every finished trial of a sweep folder, or the rows of an earlier ``rows.jsonl``."""
    if (folder / "trials.jsonl").exists():
        rows = []
        for line in (folder / "trials.jsonl").read_text().splitlines():
            trial = json.loads(line)
            if "error" in trial:
                continue
            row = run_row(Path(trial["run_dir"]))
            row["head"] = row["setting"] = trial["setting"]
            row["data_seed"] = trial["data_seed"]
            row["key"] = f"{row['task']}-d{trial['data_seed']}-t{trial['seed']}-{trial['setting']}"
            rows.append(row)
        return rows
    path = folder / "rows.jsonl"
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
