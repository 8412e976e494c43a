#!/usr/bin/env python
"""The reliability study of issue 7: named settings x datasets x dataset seeds x training seeds.

Every setting is a list of extra ``superb run`` arguments on top of the *current* ``quick``
preset (unlike ``screen_demo.py``, which pins the preset of its day). One job is one
``superb run`` of a (setting, dataset, data seed) with ``--seeds K`` training seeds, run one
at a time (the machine has 2 cores). After every job the script rewrites

    OUT/rows.jsonl   one JSON object per job: per-training-seed success, final distance and
                     label calibration per column (the record the study resumes from)
    OUT/results.md   the study table: success mean +- std over every (data seed, training
                     seed) run, wins over RvS, final distance, calibration, wall time

so an interrupted study loses at most one job; rerunning the same command skips the jobs
already recorded (``--redo`` reruns them). Example (see experiments/README.md):

    SUPERB_DATA=/tmp/study/data .venv/bin/python experiments/study.py \
        --settings default,min --data-seeds 0,1,2 --train-seeds 3
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from screen_demo import load_rows, run_superb

from superb.pipeline.columns import Column


def column_name(key: str) -> str:
    return Column.parse(key).name


def column_order(key: str) -> tuple[int, int, int]:
    return Column.parse(key).order


SETTINGS: dict[str, list[str]] = {
    "default": [],
    # the default with --train-seeds 3 (network-seed variance)
    "default-3train": [],
    # the default again, recorded from a run with --methods bc,pbc,iql,rvs,superb, 3
    # training seeds and 20 episodes (the issue-6 table), so BC, %BC and IQL join the table
    "default-baselines": [],
    # pessimistic proposals: the ensemble's minimum instead of its mean
    "min": ["--set", "augment.aggregate=min"],
    "min-iter4": ["--set", "augment.aggregate=min", "--iterations", "1,2,3,4"],
    # proposal optimism
    "topk1": ["--set", "augment.top_k=1"],
    "topk3": ["--set", "augment.top_k=3"],
    # return model capacity / fit
    "qrn8": ["--set", "qrn.epochs=8"],
    "qrn512": ["--set", "qrn.hidden=[512,512,512]"],
    # discount
    "g999": ["--set", "labels.gamma=0.999"],
    # targets
    "delta10": ["--set", "targets.delta=10"],
    "delta40": ["--set", "targets.delta=40"],
    "static": ["--set", "targets.rule=static", "--set", "targets.delta=0"],
    "clip": ["--set", "targets.clip=true"],
    # policy (an MSE policy has no distribution to sample: mean actions)
    "mse": ["--set", "policy.loss=mse", "--set", "evaluation.actions=mean"],
    "pol512": ["--set", "policy.hidden=[512,512]"],
    "pol20": ["--set", "policy.epochs=20"],
    # data size
    "500k": ["--data-size", "500000"],
    "1m": ["--data-size", "1000000"],
    # more stitches (large maze)
    "iter5": ["--iterations", "1,2,3,4,5"],  # large: the registry's 1M transitions
    "200k-iter5": ["--data-size", "200000", "--iterations", "1,2,3,4,5"],
    "1m-iter5": ["--data-size", "1000000", "--iterations", "1,2,3,4,5"],
}
# Prefixes "MODIFIER+" undo a later change to the quick preset, so rows measured before it keep
# their meaning: the quick preset samples actions and clips targets since this study found
# that both help ("mean+unclipped+min" is the min setting as the preset was before).
MODIFIERS: dict[str, list[str]] = {
    "mean": ["--set", "evaluation.actions=mean"],
    "unclipped": ["--set", "targets.clip=false"],
}


def setting_args(name: str) -> list[str]:
    """The ``superb run`` arguments of a setting name such as ``mean+unclipped+min``."""
    *modifiers, base = name.split("+")
    unknown = [m for m in modifiers if m not in MODIFIERS] + ([] if base in SETTINGS else [base])
    if unknown:
        raise ValueError(f"unknown setting parts {unknown} in '{name}'")
    return [arg for m in modifiers for arg in MODIFIERS[m]] + SETTINGS[base]


DATASETS = {
    "medium": "pointmaze-medium-stitch-singletask",
    "large": "pointmaze-large-stitch-singletask",
}


def job_key(setting: str, dataset: str, data_seed: int) -> str:
    return f"{setting}-{dataset}-d{data_seed}"


def row_key(row: dict[str, Any]) -> str:
    return job_key(row["setting"], row["dataset"], row["data_seed"])


def summarize(
    setting: str, dataset: str, data_seed: int, run_dir: Path, wall: float
) -> dict[str, Any]:
    """One job's row: per training seed, each column's success, distance and calibration."""
    results = json.loads((run_dir / "results.json").read_text())
    row: dict[str, Any] = {
        "setting": setting,
        "dataset": dataset,
        "data_seed": data_seed,
        "args": " ".join(setting_args(setting)),
        "train_seeds": results["seeds"],
        "episodes": results["eval_episodes"],
        "data_size": results["dataset_info"].get("num_steps")
        or results["dataset_info"].get("size"),
        "wall_s": round(wall, 1),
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
            {
                key: float(s[key])
                for key in (
                    "mean",
                    "q95",
                    "true_mean_error",
                    "true_over_fraction",
                    "best_label_near_start",
                    "model_estimate_at_start",
                    "true_value_at_start",
                )
                if key in s
            }
            for s in stats
        ]
    return row


def run_job(
    setting: str,
    dataset: str,
    data_seed: int,
    train_seeds: int,
    out: Path,
    episodes: int,
    methods: str,
) -> dict[str, Any]:
    key = job_key(setting, dataset, data_seed)
    run_args = [
        "--dataset", DATASETS[dataset], "--methods", methods, "--episodes", str(episodes),
        "--seeds", str(train_seeds), "--data-seed", str(data_seed), *setting_args(setting),
    ]  # fmt: skip
    run_dir, wall = run_superb(run_args, out / "runs" / key, out, f"study {key}")
    return summarize(setting, dataset, data_seed, run_dir, wall)


# ------------------------------------------------------------------------- the table
def mean_std(values: list[float]) -> str:
    array = np.asarray(values, dtype=float)
    return f"{array.mean():.0f} ± {array.std():.0f}"


def group_rows(rows: list[dict[str, Any]]) -> dict[tuple[str, str], list[dict[str, Any]]]:
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["setting"], row["dataset"]), []).append(row)
    return groups


def table_lines(rows: list[dict[str, Any]]) -> list[str]:
    """The study table: one line per (setting, dataset) over all its jobs."""
    columns = sorted({c for r in rows for c in r["columns"]}, key=column_order)
    head = [
        "setting", "dataset", "runs (data x train seeds), episodes each",
        *[column_name(c) for c in columns],
        "best SB > RvS (data seeds, train seed 0)", "best SB final dist",
        "label error vs truth (last iter)", "over-estimated fraction", "wall s / job",
    ]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (setting, dataset), group in group_rows(rows).items():
        group = sorted(group, key=lambda r: r["data_seed"])
        cells = [setting, dataset]
        n_train = len(group[0]["train_seeds"])
        cells.append(f"{len(group)} x {n_train}, {group[0]['episodes']} episodes")
        per_column: dict[str, list[float]] = {}
        for column in columns:
            values = [s["success"] for r in group for s in r["columns"].get(column, [])]
            per_column[column] = values
            cells.append(mean_std(values) if values else "")
        sb = [c for c in columns if Column.parse(c).kind == "sb" and per_column[c]]
        # the best SB(n): highest mean success, then the smallest mean final distance
        mean_dist = {
            c: np.mean([s["dist"] for r in group for s in r["columns"].get(c, [])]) for c in sb
        }
        best = max(sb, key=lambda c: (np.mean(per_column[c]), -mean_dist[c])) if sb else None
        if best is not None and "rvs" in columns:
            wins = sum(
                r["columns"][best][0]["success"] > r["columns"]["rvs"][0]["success"]
                for r in group
                if best in r["columns"] and "rvs" in r["columns"]
            )
            dists = [s["dist"] for r in group for s in r["columns"][best]]
            cells += [f"{column_name(best)}: {wins}/{len(group)}"]
            cells += [f"{np.mean(dists):.2f}"]
        else:
            cells += ["", ""]
        last = [r["labels"][k][-1] for r in group for k in r["labels"] if r["labels"][k]]
        errors = [s["true_mean_error"] for s in last if "true_mean_error" in s]
        overs = [s["true_over_fraction"] for s in last if "true_over_fraction" in s]
        cells.append(f"{np.mean(errors):.0f}" if errors else "")
        cells.append(f"{np.mean(overs):.3f}" if overs else "")
        cells.append(f"{np.mean([r['wall_s'] for r in group]):.0f}")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def detail_lines(rows: list[dict[str, Any]]) -> list[str]:
    """Per job: success / final distance per training seed for every column."""
    columns = sorted({c for r in rows for c in r["columns"]}, key=column_order)
    head = ["setting", "dataset", "data seed", *[column_name(c) for c in columns]]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        cells = [row["setting"], row["dataset"], str(row["data_seed"])]
        for column in columns:
            seeds = row["columns"].get(column, [])
            cells.append(" ".join(f"{s['success']:.0f}/{s['dist']:.1f}" for s in seeds))
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def write_outputs(out: Path, rows: list[dict[str, Any]]) -> None:
    tmp = out / "rows.jsonl.tmp"
    tmp.write_text("".join(json.dumps(row) + "\n" for row in rows))
    tmp.replace(out / "rows.jsonl")
    text = [
        "Success % over evaluation episodes, mean ± std over every (data seed, training seed) "
        "run of the last evaluation; label statistics of the last SUPERB iteration.",
        "",
        *table_lines(rows),
        "",
        "Per job, one `success/final distance` per training seed:",
        "",
        *detail_lines(rows),
    ]
    (out / "results.md").write_text("\n".join(text) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--settings",
        default="default",
        help=f"comma list of {list(SETTINGS)}, each optionally prefixed by MODIFIER+ "
        f"({list(MODIFIERS)})",
    )
    parser.add_argument("--datasets", default="medium", help=f"comma list of {list(DATASETS)}")
    parser.add_argument("--data-seeds", default="0,1,2")
    parser.add_argument("--train-seeds", type=int, default=1, help="training seeds 0..K-1")
    parser.add_argument("--methods", default="rvs,superb")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--out", type=Path, default=Path("/tmp/study"))
    parser.add_argument("--redo", action="store_true", help="rerun jobs already recorded")
    parser.add_argument("--table-only", action="store_true", help="rewrite the tables only")
    opts = parser.parse_args()
    opts.out.mkdir(parents=True, exist_ok=True)
    rows = load_rows(opts.out)
    if opts.table_only:
        write_outputs(opts.out, rows)
        return
    settings = [s for s in opts.settings.split(",") if s]
    datasets = [d for d in opts.datasets.split(",") if d]
    for setting in settings:
        try:
            setting_args(setting)
        except ValueError as error:
            parser.error(str(error))
    unknown = [d for d in datasets if d not in DATASETS]
    if unknown:
        parser.error(f"unknown datasets: {unknown}")
    for dataset in datasets:
        for data_seed in (int(s) for s in opts.data_seeds.split(",")):
            for setting in settings:
                key = job_key(setting, dataset, data_seed)
                same = [r for r in rows if row_key(r) == key]
                if same and not opts.redo:
                    print(f"[study] {key}: recorded, skipped", flush=True)
                    continue
                try:
                    row = run_job(
                        setting,
                        dataset,
                        data_seed,
                        opts.train_seeds,
                        opts.out,
                        opts.episodes,
                        opts.methods,
                    )
                except RuntimeError as error:
                    print(f"[study] {error}", flush=True)
                    continue
                rows = [r for r in rows if r not in same] + [row]
                write_outputs(opts.out, rows)
                print(f"[study] {key}: done in {row['wall_s']:.0f} s", flush=True)
    write_outputs(opts.out, rows)


if __name__ == "__main__":
    main()
