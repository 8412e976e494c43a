"""Which target rule should a Gym column's policy be asked with? The trained policies of a
`superb sweep` over Gym sets, re-scored by `superb evaluate` with other target fields, against
the score each trial reported with its own.

The re-scored rows are the JSON files `superb evaluate RUN --set FIELD=VALUE --out FILE`
wrote, named ``SETTING-DATASET-sSEED-VARIANT.json`` in one folder, e.g.::

    superb evaluate SWEEP/runs/time-aware/hopper-medium-replay/data0-seed1 \\
        --set targets.aggregate=mean \\
        --out TARGETS/time-aware-hopper-medium-replay-s1-aggregate-mean.json

Usage (from the repository root)::

    python experiments/gym_target_rules.py SWEEP TARGETS --dataset hopper-medium-replay

One table per sweep setting: a row per rule, a cell per column with the mean score over the
seeds found, each seed's score and the mean start target (the return asked at the start).
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from statistics import mean

COLUMNS = {"rvs": "RvS", "sb1": "SB(1)", "sb2": "SB(2)", "sb3": "SB(3)"}


def trial_rows(sweep: Path, setting: str, dataset: str) -> dict[int, dict[str, tuple]]:
    """Per training seed, each column's (score, start target) as the trial reported it."""
    rows: dict[int, dict[str, tuple]] = {}
    for run in sorted((sweep / "runs" / setting / dataset).glob("data0-seed*")):
        results = json.loads((run / "results.json").read_text())
        seed = int(run.name.removeprefix("data0-seed"))
        rows[seed] = {
            column: (records[0]["last"]["score"], records[0]["last"]["start_target"])
            for column, records in results["records"].items()
        }
    return rows


def rescored_rows(targets: Path, setting: str, dataset: str) -> dict[str, dict[int, dict]]:
    """Per variant and training seed, each column's (score, start target) re-scored."""
    pattern = re.compile(rf"{re.escape(setting)}-{re.escape(dataset)}-s(\d+)-(.+)\.json")
    rows: dict[str, dict[int, dict[str, tuple]]] = {}
    for path in sorted(targets.glob("*.json")):
        match = pattern.fullmatch(path.name)
        if match is None:
            continue
        seed, variant = int(match.group(1)), match.group(2)
        for row in json.loads(path.read_text())["rows"]:
            cell = (row["score"], row["start_target"])
            rows.setdefault(variant, {}).setdefault(seed, {})[row["column"]] = cell
    return rows


def cell(per_seed: dict[int, dict[str, tuple]], column: str) -> str:
    found = [per_seed[s][column] for s in sorted(per_seed) if column in per_seed[s]]
    if not found:
        return ""
    scores = "/".join(f"{score:.0f}" for score, _ in found)
    target = mean(t for _, t in found)
    return f"{mean(s for s, _ in found):.1f} ({scores}; {target:,.0f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sweep", type=Path)
    parser.add_argument("targets", type=Path)
    parser.add_argument("--dataset", required=True)
    parser.add_argument("--settings", default="state-only,time-aware")
    args = parser.parse_args()
    for setting in args.settings.split(","):
        table = {"the trial's": trial_rows(args.sweep, setting, args.dataset)}
        table.update(rescored_rows(args.targets, setting, args.dataset))
        print(f"\n{args.dataset}, {setting}: mean score (per seed; mean start target)\n")
        print("| targets | " + " | ".join(COLUMNS.values()) + " |")
        print("|---" * (len(COLUMNS) + 1) + "|")
        for variant, per_seed in table.items():
            print(f"| {variant} | " + " | ".join(cell(per_seed, c) for c in COLUMNS) + " |")


if __name__ == "__main__":
    main()
