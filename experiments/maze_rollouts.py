"""Where do the policies of a finished maze run (point or ant) go? Rollout traces over the
dataset's xy.

Re-runs the evaluation of some columns of a finished ``superb run`` directory exactly as the
run did (same env seeds, same action noise, same target rule: the replayed scores equal the
run's), records every episode's xy
path and the target return the policy was asked for at each step, and writes:

* ``rollouts.png``: one panel per column, the paths over the dataset's xy (grey), start and
  goal marked, each path ending in a dot (green: success);
* ``rollouts.npz``: every path, length, target sequence, success and goal per column;
* ``rollouts.md``: per column, success, mean final and closest distance to the goal, where
  the stalled episodes end (their mean xy), and the target asked for at the end of the
  episode against the start's.

Usage (from the repository root, after a run)::

    python experiments/maze_rollouts.py RUN_DIR --columns rvs,sb2,sb3,iql [--seed 0]

It reads only files the run wrote; it needs the run's dataset (cached or on disk).
"""

from __future__ import annotations

import argparse
import textwrap
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from superb.common.seeding import stage_seed
from superb.envs.evaluate import NO_TARGETS, evaluate_policy
from superb.envs.make import make_env
from superb.pipeline.columns import Column
from superb.pipeline.run import prepare_inputs
from superb.pipeline.rundir import load_run_config
from superb.pipeline.stages import target_rule


def _recorder(policy: Any, paths: list[np.ndarray], asked: list[np.ndarray | None]) -> Any:
    """``policy`` that also keeps every step's xy (the first two observation entries) and
    the target return it was asked for."""

    def act(observations: np.ndarray, targets: np.ndarray | None) -> np.ndarray:
        paths.append(np.array(observations[:, :2]))
        asked.append(None if targets is None else np.array(targets))
        return policy(observations, targets)

    return act


def _column_policy(
    run_dir: Path, seed: int, column: Column, config: Any, setup: Any, mean: bool, delta: Any
) -> Any:
    """(action function as the run sampled it, or its mean action, target rule) for one
    column."""
    folder = run_dir / f"seed-{seed}"
    noise = np.random.default_rng(stage_seed(seed, 50, column.seed_index))
    if column.kind == "iql":
        from superb.agents import iql

        model = iql.load_iql(folder / "policy-iql.msgpack")
        if mean:
            return (lambda o, g: iql.act(model, o)), NO_TARGETS
        return (lambda o, g: iql.sample_actions(model, o, noise)), NO_TARGETS
    from superb.agents.rvs import act as mean_action
    from superb.agents.rvs import load_policy, sample_actions
    from superb.core.qrn import load_qrn

    model = load_policy(folder / f"policy-{column.key}.msgpack")
    act = lambda o, g: (  # noqa: E731
        mean_action(model, o, g) if mean else sample_actions(model, o, g, noise)
    )
    if not column.conditioned:
        return act, NO_TARGETS
    iteration = column.n if column.kind == "sb" else 0
    targets = config.targets if delta is None else replace(config.targets, delta=delta)
    rule = target_rule(targets, setup, load_qrn(folder / f"qrn-{iteration}.msgpack"))
    return act, rule


def rollouts(
    run_dir: Path,
    columns: list[str],
    seed: int,
    mean: bool = False,
    delta: float | None = None,
) -> dict[str, dict[str, Any]]:
    """Every column's evaluation episodes, replayed as the run ran them (or with mean actions,
    or another target delta)."""
    plan, config = load_run_config(run_dir)
    if config.targets.rule != "dynamic":
        raise SystemExit(f"{run_dir}: only runs with dynamic targets")
    inputs = prepare_inputs(plan, config, progress=False)
    spec = inputs.spec
    traces: dict[str, dict[str, Any]] = {"_data": {"xy": inputs.data.observations[:, :2]}}
    for key in columns:
        column = Column.parse(key)
        policy, rule = _column_policy(run_dir, seed, column, config, inputs.setup, mean, delta)
        paths: list[np.ndarray] = []
        asked: list[np.ndarray | None] = []
        results = evaluate_policy(
            _recorder(policy, paths, asked),
            rule,
            lambda env_seed: make_env(spec, seed=env_seed),
            plan.eval_episodes,
            seed=stage_seed(seed, 20) % 1_000_000,
            progress=True,
        )
        traces[key] = {
            "paths": np.stack(paths, axis=1),  # (episodes, steps, 2)
            "targets": None if asked[0] is None else np.stack(asked, axis=1),
            "lengths": results.lengths,
            "success": results.successes,
            "final_distance": results.final_distances,
            "goals": _goals(spec, stage_seed(seed, 20) % 1_000_000, plan.eval_episodes),
        }
    return traces


def _goals(spec: Any, seed: int, episodes: int) -> np.ndarray:
    """Each evaluation episode's goal xy, from envs made and reset as the evaluator does
    (D4RL's AntMaze draws goal noise per reset; OGBench's single-task goal is fixed)."""
    goals = []
    for i in range(episodes):
        env = make_env(spec, seed=seed + i)
        _, info = env.reset(seed=seed + i)
        goal = info.get("goal")
        goals.append(env.unwrapped.cur_goal_xy if goal is None else goal)
        env.close()
    return np.asarray(goals, dtype=np.float64)


def table(traces: dict[str, dict[str, Any]]) -> str:
    rows = [
        "| column | success % | final distance | closest distance | stalled episodes end at "
        "(mean xy) | target at start -> end |",
        "|---|---|---|---|---|---|",
    ]
    for key, trace in traces.items():
        if key == "_data":
            continue
        paths, lengths, goals = trace["paths"], trace["lengths"], trace["goals"]
        ends = np.stack([paths[i, lengths[i] - 1] for i in range(len(lengths))])
        closest = [
            np.linalg.norm(paths[i, :length] - goals[i], axis=1).min()
            for i, length in enumerate(lengths)
        ]
        stalled = ~trace["success"]
        where = "-" if not stalled.any() else "({:.1f}, {:.1f})".format(*ends[stalled].mean(0))
        targets = "-"
        if trace["targets"] is not None:
            first = trace["targets"][:, 0].mean()
            last = np.mean([trace["targets"][i, lengths[i] - 1] for i in range(len(lengths))])
            targets = f"{first:.0f} -> {last:.0f}"
        rows.append(
            f"| {key} | {100 * trace['success'].mean():.0f} | "
            f"{np.nanmean(trace['final_distance']):.1f} | {np.mean(closest):.1f} | {where} | "
            f"{targets} |"
        )
    return "\n".join(rows)


def plot(traces: dict[str, dict[str, Any]], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = [k for k in traces if k != "_data"]
    fig, axes = plt.subplots(1, len(keys), figsize=(4.2 * len(keys), 4.4), squeeze=False)
    xy = traces["_data"]["xy"]
    sample = xy[np.random.default_rng(0).choice(len(xy), min(len(xy), 60_000), replace=False)]
    for ax, key in zip(axes[0], keys, strict=True):
        trace = traces[key]
        ax.scatter(sample[:, 0], sample[:, 1], s=0.3, color="0.85", rasterized=True)
        for i, length in enumerate(trace["lengths"]):
            p = trace["paths"][i, :length]
            ax.plot(p[:, 0], p[:, 1], lw=0.8, alpha=0.7)
            ax.plot(*p[-1], "o", ms=4, color="tab:green" if trace["success"][i] else "tab:red")
        ax.plot(*trace["paths"][0, 0], "k^", ms=8, label="start")
        ax.plot(*trace["goals"].mean(0), "k*", ms=12, label="goal")
        ax.set_title(f"{key}: {100 * trace['success'].mean():.0f} % success")
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    axes[0][0].legend(loc="lower right", fontsize=8)
    fig.suptitle("\n".join(textwrap.wrap(title, width=45 * len(keys))))  # fits one panel
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--columns", default="rvs,sb3,iql")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=None, help="folder (default: RUN_DIR)")
    parser.add_argument("--mean", action="store_true", help="mean actions, not sampled")
    parser.add_argument("--delta", type=float, default=None, help="target delta (run's)")
    args = parser.parse_args()
    out = args.out or args.run_dir
    out.mkdir(parents=True, exist_ok=True)
    traces = rollouts(args.run_dir, args.columns.split(","), args.seed, args.mean, args.delta)
    text = table(traces)
    (out / "rollouts.md").write_text(text + "\n")
    arrays = {
        f"{key}_{name}": value
        for key, trace in traces.items()
        if key != "_data"
        for name, value in trace.items()
        if value is not None
    }
    np.savez_compressed(out / "rollouts.npz", **arrays)
    actions = "mean actions" if args.mean else "sampled actions"
    plot(traces, out / "rollouts.png", f"{args.run_dir.name} ({actions})")
    print(text)
    print(f"plot: {out / 'rollouts.png'}")


if __name__ == "__main__":
    main()
