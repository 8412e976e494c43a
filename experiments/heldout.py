#!/usr/bin/env python
"""Held-out check of the current ``quick`` preset: tasks, dataset seeds and training seeds
that the preset's tuning never saw.

The quick preset was chosen on ``pointmaze-medium-stitch-singletask`` task 1, dataset seeds
0-2, training seeds 0-2 (``screen_demo.py``, ``study.py``). This script runs it, unchanged, on
tasks 2-5 of the medium stitch maze and tasks 1-5 of the large one, dataset seeds 3, 4, 5 and
training seeds 3, 4, 5, with the columns BC, %BC, RvS and SB(1..3). One job is one
``superb run`` of one (task, dataset seed, training seed), so an interrupted check loses at
most one job; rerunning the same command skips what is recorded in ``OUT/rows.jsonl``, and
``OUT/heldout.md`` holds the tables (success mean ± std over runs per task and per maze,
final distance, wall time per job; ``OUT/results.md`` the study's own layout) and
``OUT/heldout.png`` the success per task as bars. Training
seeds run in the outer loop: the first pass covers every task and dataset seed with one
training seed. Example (about 2.5 min per job on the 2-core machine, 81 jobs in all):

    SUPERB_DATA=/tmp/heldout/data .venv/bin/python experiments/heldout.py --out /tmp/heldout
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import numpy as np
from screen_demo import load_rows, run_superb
from study import column_name, summarize, write_outputs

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


COLUMNS = ("bc", "pbc", "rvs", "sb1", "sb2", "sb3")


def _cells(rows: list[dict[str, Any]], key: str) -> list[str]:
    """Per column: success mean ± std over runs and, with ``key="dist"``, mean distance."""
    cells = []
    for column in COLUMNS:
        values = np.array([s[key] for r in rows for s in r["columns"].get(column, [])], float)
        if values.size == 0:
            cells.append("")
        elif key == "success":
            cells.append(f"{values.mean():.0f} ± {values.std():.0f}")
        else:
            cells.append(f"{values.mean():.1f}")
    return cells


def heldout_tables(rows: list[dict[str, Any]]) -> str:
    """Success and final distance per task and per maze, over every (data, training) seed run."""
    groups: dict[str, list[dict[str, Any]]] = {}
    for task in TASKS:
        if task_rows := [r for r in rows if r["dataset"] == task]:
            groups[task] = task_rows
    for maze in ("medium", "large"):
        if maze_rows := [r for r in rows if r["dataset"].startswith(maze)]:
            groups[f"**{maze}, all tasks**"] = maze_rows
    head = ["task", "runs", *map(column_name, COLUMNS), "best SB(n) (hindsight)", "s / job"]
    lines = [
        "Success % (mean ± std over runs; one run = one dataset seed x one training seed, "
        "20 evaluation episodes):",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for name, group in groups.items():
        means = {
            c: np.mean([s["success"] for r in group for s in r["columns"].get(c, [])])
            for c in ("sb1", "sb2", "sb3")
        }
        best = max(means, key=lambda c: means[c])
        best_text = column_name(best) if means[best] > 0 else "none reaches the goal"
        wall = np.mean([r["wall_s"] for r in group])
        cells = [name, str(len(group)), *_cells(group, "success"), best_text, f"{wall:.0f}"]
        lines.append("| " + " | ".join(cells) + " |")
    head = ["task", *map(column_name, COLUMNS)]
    lines += [
        "",
        "Mean final distance to the goal (success tolerance 1.0):",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for name, group in groups.items():
        lines.append("| " + " | ".join([name, *_cells(group, "dist")]) + " |")
    return "\n".join(lines) + "\n"


def plot_heldout(rows: list[dict[str, Any]], path: Path) -> None:
    """Grouped bars: success per task for every column, mean ± std over runs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = [t for t in TASKS if any(r["dataset"] == t for r in rows)]
    if not tasks:
        return
    fig, ax = plt.subplots(figsize=(11, 4))
    width = 0.8 / len(COLUMNS)
    for k, column in enumerate(COLUMNS):
        values = [
            [s["success"] for r in rows if r["dataset"] == t for s in r["columns"].get(column, [])]
            for t in tasks
        ]
        mean = [np.mean(v) if v else np.nan for v in values]
        std = [np.std(v) if v else 0.0 for v in values]
        x = np.arange(len(tasks)) + (k - (len(COLUMNS) - 1) / 2) * width
        ax.bar(x, mean, width, yerr=std, capsize=2, label=column_name(column))
    runs = len(rows) // len(tasks)
    ax.set_xticks(np.arange(len(tasks)), tasks, rotation=20)
    ax.set_ylabel("success % (mean ± std over runs)")
    ax.set_ylim(0, 105)
    fig.suptitle(f"The quick preset on held-out tasks and seeds (about {runs} runs per task)")
    ax.legend(ncol=len(COLUMNS), fontsize=8, loc="lower center", bbox_to_anchor=(0.5, 1.0))
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_all(out: Path, rows: list[dict[str, Any]]) -> None:
    write_outputs(out, rows)
    (out / "heldout.md").write_text(heldout_tables(rows))
    plot_heldout(rows, out / "heldout.png")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", default=",".join(TASKS), help=f"comma list of {list(TASKS)}")
    parser.add_argument("--data-seeds", default="3,4,5")
    parser.add_argument("--train-seeds", default="3,4,5")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--out", type=Path, default=Path("/tmp/heldout"))
    parser.add_argument("--table-only", action="store_true", help="rewrite the tables only")
    opts = parser.parse_args()
    tasks = [t for t in opts.tasks.split(",") if t]
    unknown = [t for t in tasks if t not in TASKS]
    if unknown:
        parser.error(f"unknown tasks: {unknown}")
    opts.out.mkdir(parents=True, exist_ok=True)
    rows = load_rows(opts.out)
    if opts.table_only:
        write_all(opts.out, rows)
        return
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
                write_all(opts.out, rows)
                print(f"[heldout] {key}: done in {row['wall_s']:.0f} s", flush=True)
    write_all(opts.out, rows)


if __name__ == "__main__":
    main()
