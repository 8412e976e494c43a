"""How far can SUPERB's labels reach on an AntMaze run's data with no return-model error, and
how much of that does the proposal rule give up?

For each proposal rule (the mean of the top k of 20 quantiles; ``max``: the largest label),
SUPERB's own backward induction (:func:`superb.core.augment.relabel`, the run's discount,
rewards and end rule) runs for ``--iterations`` rounds with the return model replaced by the
labels of the steps in the same ``--cell`` square of the plane
(:func:`superb.tabular.stitching.cell_proposals`). Beside them: the run's own labels and the
tabular stitching limit with at most n switches
(:func:`superb.tabular.stitching.data_steps_to_goal`), which ``max`` reaches exactly.
Minutes on one core for a 1M-step set.

Usage (from the repository root, after a run on a D4RL AntMaze dataset)::

    python experiments/antmaze_tabular_superb.py RUN_DIR [--seed 0] [--cell 0.1]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from superb.envs.diagnostics import value_of_steps
from superb.pipeline.run import prepare_inputs
from superb.pipeline.rundir import load_run_config
from superb.tabular.stitching import data_steps_to_goal, tabular_superb_labels


def within_square_spread(labels: np.ndarray, squares: np.ndarray) -> float:
    """The labels' standard deviation among the steps of one square, pooled over squares: how
    much a label says about the action beyond where the ant is (0 when position decides it)."""
    counts = np.bincount(squares)
    means = np.bincount(squares, labels) / np.maximum(counts, 1)
    return float(np.sqrt(np.mean((labels - means[squares]) ** 2)))


def summary(
    labels: np.ndarray, near_start: np.ndarray, far: np.ndarray, squares: np.ndarray
) -> str:
    return (
        f"{labels.mean():.1f} | {labels[near_start].mean():.1f} | "
        f"{labels[near_start].max():.1f} | {labels[far].mean():.1f} "
        f"| {within_square_spread(labels, squares):.1f}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cell", type=float, default=0.1, help="the squares' side (units)")
    parser.add_argument("--iterations", type=int, default=3)
    parser.add_argument("--rules", default="5,2,1,max", help="comma list: top k of 20, or max")
    parser.add_argument("--start", default="0,0", help="x,y of the evaluation start")
    parser.add_argument(
        "--no-limits", action="store_true", help="skip the stitching limits (the slow rows)"
    )
    args = parser.parse_args()
    plan, config = load_run_config(args.run_dir)
    inputs = prepare_inputs(plan, config, progress=False, truth=False)
    data, setup = inputs.data, inputs.setup
    xy = np.asarray(data.observations)[:, :2]
    goal_steps = np.asarray(data.rewards) > 0
    goal = xy[goal_steps].mean(axis=0)
    start = np.array([float(v) for v in args.start.split(",")])
    near_start = np.linalg.norm(xy - start, axis=1) < 2.0
    far = np.linalg.norm(xy - goal, axis=1) > 10.0
    _, squares = np.unique(np.floor(xy / args.cell).astype(np.int64), axis=0, return_inverse=True)
    squares = squares.ravel()

    print(f"cell {args.cell:g}; {plan.dataset}, end rule {setup.end_rule}, gamma {setup.gamma}")
    print(
        "| labels | iteration | mean | mean within 2 of the start | best there "
        "| mean 10+ from goal | spread within a square |"
    )
    print("|---|---|---|---|---|---|---|")
    with np.load(args.run_dir / f"seed-{args.seed}" / "labels.npz", allow_pickle=False) as run:
        for n in range(args.iterations + 1):
            if f"labels_{n}" in run.files:
                print(
                    f"| the run's | {n} | {summary(run[f'labels_{n}'], near_start, far, squares)} |"
                )
    for n in [] if args.no_limits else [*range(args.iterations + 1), None]:
        steps = data_steps_to_goal(data, args.cell, n)
        limit = value_of_steps(np.where(np.isfinite(steps), steps, 1e9), setup.gamma)
        switches = "any" if n is None else n
        row = summary(limit, near_start, far, squares)
        print(f"| stitching limit, {switches} switches | {switches} | {row} |", flush=True)
    for rule in args.rules.split(","):
        top_k = None if rule == "max" else int(rule)
        name = "largest label" if top_k is None else f"top {top_k} of 20"
        labels = tabular_superb_labels(data, setup, args.cell, top_k, args.iterations)
        for n in range(1, args.iterations + 1):
            row = summary(labels[n], near_start, far, squares)
            print(f"| tabular, {name} | {n} | {row} |", flush=True)


if __name__ == "__main__":
    main()
