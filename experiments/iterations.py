"""Issue 18's study: fixed N = 1..4 against ``--iterations auto``, with and without the
bounded return-model head, on tasks and seeds that neither the quick preset nor the stopping
rule was chosen on.

One job is one (task, dataset seed, training seed, head) ``superb run`` with the columns RvS
and SB(1..4). The SB(n) columns of one run share one chain of return models (SB(n) is the
chain after n iterations), so the column ``auto`` needs no run of its own: the stopping rule
is evaluated on the run's saved labels and return models (``superb.core.stopping``) and
``auto``'s score is the score of the column it picks, exactly what ``--iterations auto`` would
train. The stopping rule was chosen on the held-out runs of issue 12 (``heldout.py``: training
seeds 3-4, dataset seeds 3-5); this study uses dataset seeds 6-8 and training seed 6.

    SUPERB_DATA=/tmp/iters/data .venv/bin/python experiments/iterations.py --out /tmp/iters
    .venv/bin/python experiments/iterations.py --out /tmp/iters --table-only
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from screen_demo import load_rows, run_superb
from study import summarize

TASKS = {
    **{f"medium-task{k}": f"pointmaze-medium-stitch-singletask-task{k}" for k in range(1, 6)},
    **{f"large-task{k}": f"pointmaze-large-stitch-singletask-task{k}" for k in range(1, 6)},
}
HEADS = {"free": [], "bounded": ["--set", "qrn.head=bounded"]}
METHODS = "rvs,superb"
ITERATIONS = "1,2,3,4"
DATA_SIZE = 200_000


def job_key(task: str, data_seed: int, train_seed: int, head: str) -> str:
    return f"{task}-d{data_seed}-t{train_seed}-{head}"


def run_job(
    task: str, data_seed: int, train_seed: int, head: str, out: Path, episodes: int
) -> dict[str, Any]:
    key = job_key(task, data_seed, train_seed, head)
    run_args = [
        "--dataset", TASKS[task], "--methods", METHODS, "--iterations", ITERATIONS,
        "--seeds", f"{train_seed}:{train_seed + 1}", "--data-seed", str(data_seed),
        "--data-size", str(DATA_SIZE), "--episodes", str(episodes), *HEADS[head],
    ]  # fmt: skip
    run_dir, wall = run_superb(run_args, out / "runs" / key, out, f"iterations {key}")
    row: dict[str, Any] = summarize("default", task, data_seed, run_dir, wall)
    row.update(key=key, head=head, task=task)
    return row


def write_rows(out: Path, rows: list[dict[str, Any]]) -> None:
    import json

    text = "".join(json.dumps(r, sort_keys=True) + "\n" for r in rows)
    tmp = out / "rows.jsonl.tmp"
    tmp.write_text(text)
    tmp.replace(out / "rows.jsonl")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", default=",".join(TASKS), help=f"comma list of {list(TASKS)}")
    parser.add_argument("--heads", default="free", help="comma list of free, bounded")
    parser.add_argument("--data-seeds", default="6,7,8")
    parser.add_argument("--train-seeds", default="6")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--out", type=Path, default=Path("/tmp/iters"))
    parser.add_argument("--table-only", action="store_true", help="rewrite the tables only")
    opts = parser.parse_args()
    tasks = [t for t in opts.tasks.split(",") if t]
    heads = [h for h in opts.heads.split(",") if h]
    if unknown := [t for t in tasks if t not in TASKS] + [h for h in heads if h not in HEADS]:
        parser.error(f"unknown tasks or heads: {unknown}")
    opts.out.mkdir(parents=True, exist_ok=True)
    rows = load_rows(opts.out)
    if opts.table_only:
        from iterations_tables import write_all

        write_all(opts.out, rows)
        return
    for head in heads:
        for train_seed in (int(s) for s in opts.train_seeds.split(",")):
            for data_seed in (int(s) for s in opts.data_seeds.split(",")):
                for task in tasks:
                    key = job_key(task, data_seed, train_seed, head)
                    if any(r.get("key") == key for r in rows):
                        print(f"[iterations] {key}: recorded, skipped", flush=True)
                        continue
                    try:
                        row = run_job(task, data_seed, train_seed, head, opts.out, opts.episodes)
                    except RuntimeError as error:
                        print(f"[iterations] {error}", flush=True)
                        continue
                    rows.append(row)
                    write_rows(opts.out, rows)
                    print(f"[iterations] {key}: done in {row['wall_s']:.0f} s", flush=True)


if __name__ == "__main__":
    main()
