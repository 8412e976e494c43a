"""Train and evaluate one return-conditioned policy on a finished AntMaze run's labels, or on
the labels perfect stitching of its data would give, without refitting any return model.

Two questions a run cannot answer alone:

* **Labels or policy?** ``--labels oracle`` trains on the tabular limit of stitching the
  run's data (:func:`superb.tabular.stitching.stitched_steps_to_goal`: the fewest recorded
  steps to the goal when the ant may switch trajectories in any ``--cell`` square, valued
  with the run's r - 1 rewards and discount) and ``--targets oracle`` asks at every step for
  that value of the ant's cell plus ``--delta``. If this policy reaches the goal where the
  run's SB(n) does not, the return model's labels are what fails; if it does not either, the
  policy and its conditioning do, whatever the labels.
* **Policy budget.** ``--labels N`` trains on the run's own ``labels_N`` with the policy
  changed by ``--set policy.FIELD=VALUE`` (epochs, batch size, weight decay) and
  ``--targets run`` evaluates with the run's return model and target rule (also changed by
  ``--set targets.FIELD=VALUE``), so each row changes one thing against the run's column.
* **Proposal rule.** ``--labels tabular`` trains on SUPERB's labels after ``--iterations``
  rounds with the return model replaced by the labels of each ``--cell`` square
  (:func:`superb.tabular.stitching.tabular_superb_labels`, proposals from the ``--top-k`` of
  20 quantiles or ``max``), with the oracle-style targets of those labels.

It prints how the run's labels compare with the oracle's and writes ``results.json`` (the
command, the policy config, the label summary and one evaluation per ``--eval-every``
epochs) and the trained ``policy.msgpack`` to ``--out``.

Usage (from the repository root, after a run on a D4RL AntMaze dataset)::

    python experiments/antmaze_policy_on_labels.py RUN_DIR --labels oracle --targets oracle \\
        --set policy.epochs=25 --out OUT
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from superb.common.seeding import stage_seed
from superb.envs.diagnostics import value_of_steps
from superb.pipeline.columns import Column
from superb.pipeline.config import apply_overrides
from superb.pipeline.run import prepare_inputs
from superb.pipeline.rundir import load_run_config
from superb.tabular.stitching import data_steps_to_goal, tabular_superb_labels


class OracleTargets:
    """Dynamic targets from the oracle: the value of the ant's cell (the nearest cell the data
    visit, for a cell they never do) plus ``delta``."""

    def __init__(self, xy: np.ndarray, values: np.ndarray, cell: float, delta: float) -> None:
        from scipy.ndimage import distance_transform_edt

        cells = np.floor(xy / cell).astype(np.int64)
        self.origin = cells.min(axis=0)
        shape = cells.max(axis=0) - self.origin + 1
        grid = np.full(tuple(shape), -np.inf)
        np.maximum.at(grid, tuple((cells - self.origin).T), values)
        _, nearest = distance_transform_edt(np.isneginf(grid), return_indices=True)
        self.grid = grid[tuple(nearest)]
        self.cell, self.delta = cell, delta

    def _values(self, observations: np.ndarray) -> np.ndarray:
        ij = np.floor(np.asarray(observations)[:, :2] / self.cell).astype(np.int64) - self.origin
        ij = np.clip(ij, 0, np.array(self.grid.shape) - 1)
        return self.grid[ij[:, 0], ij[:, 1]] + self.delta

    def initial(self, observations: np.ndarray, steps: object = None) -> np.ndarray:
        return self._values(observations)

    def update(
        self, targets: object, observations: np.ndarray, rewards: object, steps: object = None
    ) -> np.ndarray:
        return self._values(observations)


def oracle_labels(
    data: object, gamma: float, cell: float, switches: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Every step's oracle label (at most ``switches`` switches) and the steps behind it."""
    steps = data_steps_to_goal(data, cell, switches)
    return value_of_steps(np.where(np.isfinite(steps), steps, 1e9), gamma), steps


def label_summary(
    name: str, labels: np.ndarray, xy: np.ndarray, start: np.ndarray, goal: np.ndarray
) -> dict[str, float]:
    near_start = np.linalg.norm(xy - start, axis=1) < 2.0
    far = np.linalg.norm(xy - goal, axis=1) > 10.0
    return {
        "labels": name,
        "mean": float(labels.mean()),
        "best_near_start": float(labels[near_start].max()),
        "mean_near_start": float(labels[near_start].mean()),
        "mean_far_from_goal": float(labels[far].mean()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--seed", type=int, default=0, help="the run's training seed")
    parser.add_argument("--labels", default="oracle", help="'oracle' or a SUPERB iteration N")
    parser.add_argument("--targets", default="oracle", choices=("oracle", "run"))
    parser.add_argument("--cell", type=float, default=0.5, help="the oracle's square (units)")
    parser.add_argument(
        "--switches", type=int, default=None, help="the oracle's most switches (default: any)"
    )
    parser.add_argument(
        "--top-k", default="5", help="tabular labels: proposals from the top k of 20, or max"
    )
    parser.add_argument("--iterations", type=int, default=2, help="tabular labels' iterations")
    parser.add_argument("--delta", type=float, default=0.0, help="added to oracle targets")
    parser.add_argument("--set", action="append", default=[], help="policy.F=V or targets.F=V")
    parser.add_argument("--eval-every", type=int, default=25)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--start", default="0,0", help="x,y of the evaluation start")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    if args.labels not in ("oracle", "tabular") and not args.labels.isdigit():
        parser.error(f"--labels: 'oracle', 'tabular' or an iteration number, got {args.labels!r}")
    if args.targets == "run" and not args.labels.isdigit():
        parser.error("--targets run needs --labels N: the run's return model of iteration N")
    if bad := [s for s in args.set if not s.startswith(("policy.", "targets."))]:
        parser.error(f"--set: only policy.* and targets.* change here, got {bad[0]!r}")

    from superb.agents.rvs import save_policy, train_policy
    from superb.core.qrn import load_qrn
    from superb.pipeline.stages import evaluator, policy_actions, target_rule

    plan, config = load_run_config(args.run_dir)
    config = apply_overrides(config, args.set)
    inputs = prepare_inputs(plan, config, progress=False, truth=False)
    data, gamma = inputs.data, inputs.setup.gamma
    xy = np.asarray(data.observations)[:, :2]
    goal = xy[np.asarray(data.rewards) > 0].mean(axis=0)
    start = np.array([float(v) for v in args.start.split(",")])
    folder = args.run_dir / f"seed-{args.seed}"

    t0 = time.perf_counter()
    oracle, oracle_steps = oracle_labels(data, gamma, args.cell, args.switches)
    most = "any" if args.switches is None else args.switches
    name = f"oracle (cell {args.cell:g}, {most} switches)"
    summaries = [label_summary(name, oracle, xy, start, goal)]
    summaries[0]["reachable"] = float(np.isfinite(oracle_steps).mean())
    summaries[0]["seconds"] = round(time.perf_counter() - t0, 1)
    with np.load(folder / "labels.npz", allow_pickle=False) as archive:
        run_labels = {k: archive[k] for k in archive.files if k.startswith("labels_")}
    for name in sorted(run_labels, key=lambda k: int(k[7:])):
        row = label_summary(f"run {name[7:]}", run_labels[name], xy, start, goal)
        row["mean_error_vs_oracle"] = float(np.mean(run_labels[name] - oracle))
        row["correlation_with_oracle"] = float(np.corrcoef(run_labels[name], oracle)[0, 1])
        summaries.append(row)
    print("| labels | mean | best near start | mean near start | mean 10+ from goal |")
    print("|---|---|---|---|---|")
    for row in summaries:
        print(
            f"| {row['labels']} | {row['mean']:.1f} | {row['best_near_start']:.1f} "
            f"| {row['mean_near_start']:.1f} | {row['mean_far_from_goal']:.1f} |"
        )

    if args.labels == "oracle":
        labels = oracle
        targets = OracleTargets(xy, oracle, args.cell, args.delta)
    elif args.labels == "tabular":
        top_k = None if args.top_k == "max" else int(args.top_k)
        labels = tabular_superb_labels(data, inputs.setup, args.cell, top_k, args.iterations)[-1]
        summaries.append(label_summary(f"tabular top {args.top_k}", labels, xy, start, goal))
        print(summaries[-1])
        targets = OracleTargets(xy, labels, args.cell, args.delta)
    else:
        key = f"labels_{args.labels}"
        if key not in run_labels:
            sys.exit(f"{folder / 'labels.npz'}: field {key!r}: missing")
        labels = run_labels[key]
        if args.targets == "oracle":
            targets = OracleTargets(xy, labels, args.cell, args.delta)
        else:
            model = load_qrn(folder / f"qrn-{args.labels}.msgpack")
            targets = target_rule(config.targets, inputs.setup, model, labels)
    iteration = args.labels if args.labels.isdigit() else args.iterations
    column = Column.parse(f"sb{iteration}")
    evaluate = evaluator(inputs.spec, args.episodes, args.seed, progress=False)
    evaluations: list[dict[str, float]] = []
    started = time.perf_counter()

    def on_epoch(epoch: int, model: object) -> None:
        actions = policy_actions(config.evaluation.actions, args.seed, column, model)
        row = {"epoch": epoch, **evaluate(actions, targets)}
        row["seconds"] = round(time.perf_counter() - started, 1)
        evaluations.append(row)
        print(
            f"epoch {epoch}: success {row['success']:.0%}, final distance "
            f"{row['final_distance']:.1f}, start target {row['start_target']:.1f}",
            flush=True,
        )

    policy_config = config.policy
    every = min(args.eval_every, policy_config.epochs)
    model = train_policy(
        np.asarray(data.observations),
        np.asarray(data.actions),
        labels,
        policy_config,
        stage_seed(args.seed, 30, column.seed_index),  # the run's own policy seed
        progress=True,
        on_epoch=on_epoch,
        every=every,
    )
    if not evaluations or evaluations[-1]["epoch"] != policy_config.epochs:
        on_epoch(policy_config.epochs, model)
    args.out.mkdir(parents=True, exist_ok=True)
    save_policy(args.out / "policy.msgpack", model, {"labels": args.labels, "cell": args.cell})
    record = {
        "command": " ".join(["python", *sys.argv]),
        "run": str(args.run_dir),
        "labels": args.labels,
        "targets": args.targets,
        "cell": args.cell,
        "switches": args.switches,
        "top_k": args.top_k,
        "iterations": args.iterations,
        "delta": args.delta,
        "policy": dataclasses.asdict(policy_config),
        "target_config": dataclasses.asdict(config.targets),
        "label_summary": summaries,
        "evaluations": evaluations,
    }
    path = args.out / "results.json"
    path.with_suffix(".tmp").write_text(json.dumps(record, indent=1, default=list))
    path.with_suffix(".tmp").replace(path)


if __name__ == "__main__":
    main()
