"""Success against the target offset delta for one finished AntMaze run, from the rows that
``superb evaluate RUN --set targets.delta=D [--set evaluation.actions=sample] --out F`` wrote.

Usage (from the repository root)::

    python experiments/antmaze_target_plot.py experiments/antmaze-paper/targets \\
        docs/figures/antmaze-medium-diverse-paper-size-delta.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

REFERENCES = {"paper's SB(2) (D4RL file)": 80.8, "IQL on these data (3 seeds)": 73.3}


def rows(folder: Path) -> dict[str, list[tuple[float, float]]]:
    """(delta, success %) per action mode, from the runs re-scored with a delta only."""
    series: dict[str, list[tuple[float, float]]] = {"mean": [], "sample": []}
    for path in sorted(folder.glob("*.json")):
        record = json.loads(path.read_text())
        if "/bootstrap/" not in record["run_dir"]:
            continue
        changes = dict(item.split("=", 1) for item in record["overrides"])
        if set(changes) - {"targets.delta", "evaluation.actions"}:
            continue  # another target rule
        delta = float(changes.get("targets.delta", 0.0))
        mode = changes.get("evaluation.actions", "mean")
        series[mode].append((delta, 100 * record["rows"][0]["success"]))
    return {mode: sorted(points) for mode, points in series.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", type=Path)
    parser.add_argument("out", type=Path)
    args = parser.parse_args()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for mode, points in rows(args.folder).items():
        if points:
            ax.plot(
                *zip(*points, strict=True),
                marker="o",
                label=f"SB(2), {'sampled' if mode == 'sample' else mode} actions",
            )
    for (name, value), style in zip(REFERENCES.items(), ("--", ":"), strict=True):
        ax.axhline(value, color="grey", linestyle=style, label=name)
    ax.set_xlabel("delta added to the return model's target")
    ax.set_ylabel("success % (100 episodes)")
    ax.set_ylim(0, 100)
    ax.set_title("antmaze-medium-diverse, paper size, bootstrap end rule, seed 0")
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)


if __name__ == "__main__":
    main()
