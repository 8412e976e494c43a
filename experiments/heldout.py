#!/usr/bin/env python
"""Held-out check of the current ``quick`` preset: tasks, dataset seeds and training seeds
that the preset's tuning never saw.

The quick preset was chosen on ``pointmaze-medium-stitch-singletask`` task 1, dataset seeds
0-2, training seeds 0-2 (``screen_demo.py``, ``study.py``). This script runs it, unchanged, on
tasks 2-5 of the medium stitch maze and tasks 1-5 of the large one, dataset seeds 3, 4, 5 and
training seeds 3, 4, 5, with the columns BC, %BC, RvS and SB(1..3). One job is one
``superb run`` of one (task, dataset seed, training seed), so an interrupted check loses at
most one job; rerunning the same command skips what is recorded in ``OUT/rows.jsonl``, and
``OUT/results.md`` holds the tables (success mean ± std over runs, final distance, wall time
per job). Training seeds run in the outer loop: the first pass covers every task and dataset
seed with one training seed. Example (about 2.5 min per job on the 2-core machine):

    SUPERB_DATA=/tmp/heldout/data .venv/bin/python experiments/heldout.py --out /tmp/heldout
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from screen_demo import load_rows, run_superb
from study import summarize, write_outputs

TASKS = {
    **{f"medium-task{k}": f"pointmaze-medium-stitch-singletask-task{k}" for k in (2, 3, 4, 5)},
    **{f"large-task{k}": f"pointmaze-large-stitch-singletask-task{k}" for k in (1, 2, 3, 4, 5)},
}
METHODS = "bc,pbc,rvs,superb"
ITERATIONS = "1,2,3"
DATA_SIZE = 200_000  # the demo's size, for both mazes


def job_key(task: str, data_seed: int, train_seed: int) -> str:
    return f"{task}-d{data_seed}-t{train_seed}"


def run_job(task: str, data_seed: int, train_seed: int, out: Path, episodes: int) -> dict:
    key = job_key(task, data_seed, train_seed)
    run_args = [
        "--dataset", TASKS[task], "--methods", METHODS, "--iterations", ITERATIONS,
        "--seeds", f"{train_seed}:{train_seed + 1}", "--data-seed", str(data_seed),
        "--data-size", str(DATA_SIZE), "--episodes", str(episodes),
    ]  # fmt: skip
    run_dir, wall = run_superb(run_args, out / "runs" / key, out, f"heldout {key}")
    row: dict[str, Any] = summarize("default", task, data_seed, run_dir, wall)
    row["key"] = key
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", default=",".join(TASKS), help=f"comma list of {list(TASKS)}")
    parser.add_argument("--data-seeds", default="3,4,5")
    parser.add_argument("--train-seeds", default="3,4,5")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--out", type=Path, default=Path("/tmp/heldout"))
    opts = parser.parse_args()
    tasks = [t for t in opts.tasks.split(",") if t]
    unknown = [t for t in tasks if t not in TASKS]
    if unknown:
        parser.error(f"unknown tasks: {unknown}")
    opts.out.mkdir(parents=True, exist_ok=True)
    rows = load_rows(opts.out)
    for train_seed in (int(s) for s in opts.train_seeds.split(",")):
        for data_seed in (int(s) for s in opts.data_seeds.split(",")):
            for task in tasks:
                key = job_key(task, data_seed, train_seed)
                if any(r.get("key") == key for r in rows):
                    print(f"[heldout] {key}: recorded, skipped", flush=True)
                    continue
                try:
                    row = run_job(task, data_seed, train_seed, opts.out, opts.episodes)
                except RuntimeError as error:
                    print(f"[heldout] {error}", flush=True)
                    continue
                rows.append(row)
                write_outputs(opts.out, rows)
                print(f"[heldout] {key}: done in {row['wall_s']:.0f} s", flush=True)
    write_outputs(opts.out, rows)


if __name__ == "__main__":
    main()
