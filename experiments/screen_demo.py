#!/usr/bin/env python
"""Screen settings for the default demo (`superb run` with no arguments).

Runs named settings (each a list of extra `superb run` arguments on top of the quick preset)
over the dataset seeds given on the command line, ONE RUN AT A TIME, and after every run
rewrites

    OUT/rows.jsonl    one JSON object per (setting, data seed): the source of truth
    OUT/results.csv   the same rows, flat
    OUT/results.md    a Markdown table (success % / final distance per column, label stats)

so partial results survive an interrupted screen. A (setting, seed) pair already in
rows.jsonl is skipped unless --redo is given, which makes the screen resumable: rerun the
same command and only the missing runs are done.

Example (see experiments/README.md):

    SUPERB_DATA=/tmp/screen/data .venv/bin/python experiments/screen_demo.py \
        --seeds 0 --settings base,topk2,topk1

Per run it records, for RvS and every SB(n): the last evaluation's success rate (percent),
final distance to the goal and the target at the start; the label statistics per iteration
(mean, q95) from results.json; the largest label within START_RADIUS of the task's start
(from seed-0/labels.npz; how far the augmented labels have propagated back); and wall time.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

# Every setting is relative to the quick preset; the common arguments are added by run_one.
SETTINGS: dict[str, list[str]] = {
    "base": [],
    # proposal optimism: fewer top quantiles propagate the goal's labels faster
    "topk2": ["--set", "augment.top_k=2"],
    "topk1": ["--set", "augment.top_k=1"],
    # more stitches
    # (3,4,5: SB(1), SB(2) are the same as in the 3-iteration setting and cost time)
    "iter5": ["--iterations", "3,4,5"],
    "topk2-iter5": ["--set", "augment.top_k=2", "--iterations", "3,4,5"],
    "topk1-iter5": ["--set", "augment.top_k=1", "--iterations", "3,4,5"],
    # better-fitted return model
    "qrn8": ["--set", "qrn.epochs=8"],
    "topk2-iter5-min": [
        "--set",
        "augment.top_k=2",
        "--iterations",
        "3,4,5",
        "--set",
        "augment.aggregate=min",
    ],
    "topk1-iter5-min": [
        "--set",
        "augment.top_k=1",
        "--iterations",
        "3,4,5",
        "--set",
        "augment.aggregate=min",
    ],
    "topk2-iter5-qrn8": [
        "--set",
        "augment.top_k=2",
        "--iterations",
        "3,4,5",
        "--set",
        "qrn.epochs=8",
    ],
    "topk2-qrn8": ["--set", "augment.top_k=2", "--set", "qrn.epochs=8"],
    # evaluation targets
    "topk2-delta10": ["--set", "augment.top_k=2", "--set", "targets.delta=10"],
    "topk2-ttopk2": ["--set", "augment.top_k=2", "--set", "targets.top_k=2"],
    "topk1-ttopk1": ["--set", "augment.top_k=1", "--set", "targets.top_k=1"],
    "topk2-iter5-static": [
        "--set",
        "augment.top_k=2",
        "--iterations",
        "3,4,5",
        "--set",
        "targets.rule=static",
    ],
    "topk2-static": ["--set", "augment.top_k=2", "--set", "targets.rule=static"],
    "static": ["--set", "targets.rule=static"],
    # dynamic targets from the top quantile plus a margin (eval-only probes on saved
    # policies showed the default top-5 target sits far below the labels at junctions)
    "topk2-t1d40": [
        "--set",
        "augment.top_k=2",
        "--set",
        "targets.top_k=1",
        "--set",
        "targets.delta=40",
    ],
    "topk2-t1d20": [
        "--set",
        "augment.top_k=2",
        "--set",
        "targets.top_k=1",
        "--set",
        "targets.delta=20",
    ],
    # the whole demo as it would run by default (use with --methods bc,rvs,superb
    # --episodes 20 and an empty SUPERB_DATA to time dataset generation too)
    "demo-topk2-t1d20": [
        "--set",
        "augment.top_k=2",
        "--set",
        "targets.top_k=1",
        "--set",
        "targets.delta=20",
    ],
    "topk2-t1d40-pol30": [
        "--set",
        "augment.top_k=2",
        "--set",
        "targets.top_k=1",
        "--set",
        "targets.delta=40",
        "--set",
        "policy.epochs=30",
    ],
    "topk2-t1d40-mse": [
        "--set",
        "augment.top_k=2",
        "--set",
        "targets.top_k=1",
        "--set",
        "targets.delta=40",
        "--set",
        "policy.loss=mse",
    ],
    # policy
    "topk2-mse": ["--set", "augment.top_k=2", "--set", "policy.loss=mse"],
    "topk2-pol20": ["--set", "augment.top_k=2", "--set", "policy.epochs=20"],
    "topk1-pol20": ["--set", "augment.top_k=1", "--set", "policy.epochs=20"],
    # discount
    "g999": ["--set", "labels.gamma=0.999"],
    "topk2-g999": ["--set", "augment.top_k=2", "--set", "labels.gamma=0.999"],
    # data
    "topk2-300k": ["--set", "augment.top_k=2", "--data-size", "300000"],
}

START_XY = (0.0, 0.0)  # task 1 of pointmaze-medium starts near (0, 0)
START_RADIUS = 2.0


def superb_exe() -> str:
    """``$SUPERB_EXE``, else the ``superb`` beside this Python, else the one on the PATH."""
    if os.environ.get("SUPERB_EXE"):
        return os.environ["SUPERB_EXE"]
    local = Path(sys.executable).with_name("superb")
    return str(local) if local.exists() else (shutil.which("superb") or "superb")


def newest_run(runs_dir: Path) -> Path | None:
    found = sorted(runs_dir.glob("*/results.json"), key=lambda p: p.stat().st_mtime)
    return found[-1].parent if found else None


def start_labels(run_dir: Path) -> list[float]:
    """Largest label within START_RADIUS of the start, per iteration (seed 0's labels)."""
    path = run_dir / "seed-0" / "labels.npz"
    if not path.exists():
        return []
    with np.load(path) as z:
        xy = z["observations"][:, :2]
        near = np.linalg.norm(xy - np.asarray(START_XY), axis=1) < START_RADIUS
        keys = sorted((k for k in z.files if k.startswith("labels_")), key=lambda k: int(k[7:]))
        return [float(z[k][near].max()) if near.any() else math.nan for k in keys]


def summarize(setting: str, seed: int, run_dir: Path, wall: float, args: list[str]) -> dict:
    results = json.loads((run_dir / "results.json").read_text())
    row: dict[str, Any] = {
        "setting": setting,
        "data_seed": seed,
        "args": " ".join(args),
        "wall_s": round(wall, 1),
        "run_wall_s": round(float(results.get("wall_seconds", math.nan)), 1),
        "run_dir": str(run_dir),
        "episodes": results.get("eval_episodes"),
    }
    for column in results["columns"]:
        last = results["records"][column][0]["last"] or {}
        row[f"{column}_success"] = round(100.0 * float(last.get("success", math.nan)), 1)
        row[f"{column}_dist"] = round(float(last.get("final_distance", math.nan)), 2)
        row[f"{column}_target"] = round(float(last.get("start_target", math.nan)), 1)
    stats = results.get("label_statistics", {}).get("0", [])
    row["label_mean"] = [round(s["mean"], 1) for s in stats]
    row["label_q95"] = [round(s["q95"], 1) for s in stats]
    row["start_label_max"] = [round(v, 1) for v in start_labels(run_dir)]
    return row


# The quick preset as it was when this screen ran; settings are changes relative to it, so the
# screen means the same after the preset took the winning values.
SCREEN_BASE = [
    "--set", "augment.top_k=5", "--set", "targets.top_k=5", "--set", "targets.delta=0",
    "--set", "evaluation.actions=mean",
]  # fmt: skip


def run_superb(run_args: list[str], runs_dir: Path, out: Path, label: str) -> tuple[Path, float]:
    """``superb run --quiet RUN_ARGS --runs-dir RUNS_DIR`` with its output in RUNS_DIR/log.txt
    (SUPERB_DATA defaults to OUT/data); the new run directory and the wall time in seconds.
    Raises RuntimeError when the run fails or writes no new run directory."""
    runs_dir.mkdir(parents=True, exist_ok=True)
    cmd = [superb_exe(), "run", "--quiet", *run_args, "--runs-dir", str(runs_dir)]
    env = dict(os.environ)
    env.setdefault("SUPERB_DATA", str(out / "data"))
    print(f"[{label}] {' '.join(cmd)}", flush=True)
    before = newest_run(runs_dir)
    start = time.perf_counter()
    with (runs_dir / "log.txt").open("a") as log:
        proc = subprocess.run(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, check=False)
    wall = time.perf_counter() - start
    run_dir = newest_run(runs_dir)
    if proc.returncode != 0 or run_dir is None or run_dir == before:
        raise RuntimeError(f"{label} failed (rc {proc.returncode}); see {log.name}")
    return run_dir, wall


def run_one(setting: str, seed: int, out: Path, episodes: int, methods: str) -> dict:
    args = SETTINGS[setting]
    run_args = [
        "--methods", methods, "--episodes", str(episodes), "--data-seed", str(seed),
        *SCREEN_BASE, *args,
    ]  # fmt: skip
    runs_dir = out / "runs" / f"{setting}-s{seed}"
    run_dir, wall = run_superb(run_args, runs_dir, out, f"screen {setting} seed {seed}")
    return summarize(setting, seed, run_dir, wall, args)


# ------------------------------------------------------------------------- output files
def load_rows(out: Path) -> list[dict]:
    path = out / "rows.jsonl"
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def sb_columns(rows: list[dict]) -> list[int]:
    return sorted(
        {int(k[2:-8]) for r in rows for k in r if k.startswith("sb") and k.endswith("_success")}
    )


def fmt_cell(row: dict, column: str) -> str:
    if f"{column}_success" not in row:
        return ""
    return f"{row[f'{column}_success']:.0f} / {row[f'{column}_dist']:.1f}"


def verdict(row: dict) -> str:
    """Does the last SB(n) beat RvS? success first, final distance as the tie-break."""
    ns = [n for n in sb_columns([row])]
    if not ns or "rvs_success" not in row:
        return ""
    sb, rvs = f"sb{max(ns)}", "rvs"
    if row[f"{sb}_success"] != row[f"{rvs}_success"]:
        return "win" if row[f"{sb}_success"] > row[f"{rvs}_success"] else "loss"
    return "(dist)" if row[f"{sb}_dist"] < row[f"{rvs}_dist"] else "no"


def write_outputs(out: Path, rows: list[dict]) -> None:
    with (out / "rows.jsonl").open("w") as f:
        for row in rows:
            f.write(json.dumps(row) + "\n")
    keys: list[str] = []
    for row in rows:
        keys += [k for k in row if k not in keys]
    with (out / "results.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: (" ".join(map(str, v)) if isinstance(v, list) else v)
                             for k, v in row.items()})  # fmt: skip
    ns = sb_columns(rows)
    bc = any("bc_success" in r for r in rows)
    head = ["setting", "seed", *(["BC"] if bc else []), "RvS",
            *[f"SB({n})" for n in ns], "SB(N) vs RvS",
            "start target RvS / SB(N)", "label mean per iter", "label q95 per iter",
            "max label near start per iter", "wall s"]  # fmt: skip
    lines = [
        "Cells: success % / final distance to the goal (last evaluation). Labels: iterations "
        "0..N of training seed 0.",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    for r in rows:
        top = max([n for n in ns if f"sb{n}_success" in r], default=None)
        targets = f"{r.get('rvs_target', '')} / {r.get(f'sb{top}_target', '') if top else ''}"
        cells = [r["setting"], str(r["data_seed"]), *([fmt_cell(r, "bc")] if bc else []),
                 fmt_cell(r, "rvs"),
                 *[fmt_cell(r, f"sb{n}") for n in ns], verdict(r), targets,
                 " ".join(f"{v:.0f}" for v in r["label_mean"]),
                 " ".join(f"{v:.0f}" for v in r["label_q95"]),
                 " ".join(f"{v:.0f}" for v in r["start_label_max"]),
                 f"{r['wall_s']:.0f}"]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    (out / "results.md").write_text("\n".join(lines) + "\n")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default="0", help="dataset seeds, e.g. 0,1,2")
    parser.add_argument("--settings", default="base", help=f"comma list of {', '.join(SETTINGS)}")
    parser.add_argument("--out", type=Path, default=Path("/tmp/screen"))
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--methods", default="rvs,superb")
    parser.add_argument("--redo", action="store_true", help="rerun pairs already recorded")
    parser.add_argument("--table-only", action="store_true", help="rewrite the tables, run nothing")
    opts = parser.parse_args()
    opts.out.mkdir(parents=True, exist_ok=True)
    rows = load_rows(opts.out)
    if opts.table_only:
        write_outputs(opts.out, rows)
        return
    settings = [s.strip() for s in opts.settings.split(",") if s.strip()]
    unknown = [s for s in settings if s not in SETTINGS]
    if unknown:
        parser.error(f"unknown settings {unknown}; known: {', '.join(SETTINGS)}")
    seeds = [int(s) for s in opts.seeds.split(",")]
    for seed in seeds:
        for setting in settings:
            done = [r for r in rows if r["setting"] == setting and r["data_seed"] == seed]
            if done and not opts.redo:
                print(f"[screen] {setting} seed {seed}: recorded, skipped", flush=True)
                continue
            try:
                row = run_one(setting, seed, opts.out, opts.episodes, opts.methods)
            except RuntimeError as error:
                print(f"[screen] {error}", flush=True)
                continue
            rows = [r for r in rows if not (r["setting"] == setting and r["data_seed"] == seed)]
            rows.append(row)
            write_outputs(opts.out, rows)
            print(f"[screen] {setting} seed {seed}: {json.dumps(row)}", flush=True)
    write_outputs(opts.out, rows)


if __name__ == "__main__":
    main()
