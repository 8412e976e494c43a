"""The main job: dataset -> labels (Monte-Carlo or SUPERB) -> policies -> evaluation -> results.

One run trains, for every seed, every requested column: ``BC``, ``%BC`` (filtered BC),
``RvS`` (Monte-Carlo labels), ``SB(n)`` for each requested iteration count, and ``IQL``.
Shared work is shared: one SUPERB run with the largest ``n`` gives every SB(n) its labels,
and the QRN trained on ``labels[n]`` is both iteration ``n + 1``'s proposer and SB(n)'s target
model (``models[0]`` serves RvS's dynamic targets).

Run directory (every file written atomically)::

    config.json        the resolved config and plan (what --resume reads)
    metrics.jsonl      one record per evaluation (and .csv with the same rows)
    tensorboard/       the same scalars as TensorBoard events (when tensorboardX is installed)
    seed-S/qrn-N.msgpack, seed-S/policy-COLUMN.msgpack   checkpoints
    seed-S/labels.npz  the label of every step after every iteration, the observations and,
                       for the single-task mazes, every state's true value
    seed-S/COLUMN.json the column's evaluations (a finished stage; resume skips it)
    results.json, results.md

A killed run resumes from its last finished stage (a QRN fit, a policy with its evaluations):
every stage is deterministic given the seed, so the results equal an uninterrupted run's.
"""

from __future__ import annotations

import csv
import io
import json
import logging
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from superb.common.atomic import atomic_path, write_text
from superb.core.augment import label_setup, run_superb, stage_seed
from superb.errors import SuperbError
from superb.pipeline.config import SuperbConfig, config_from_dict, config_to_dict

__all__ = ["METHODS", "RunPlan", "column_name", "columns", "run_experiment"]

log = logging.getLogger("superb")

METHODS = ("bc", "pbc", "rvs", "superb", "iql")
COLUMN_NAMES = {"bc": "BC", "pbc": "%BC", "rvs": "RvS", "iql": "IQL"}


def column_name(column: str) -> str:
    """``sb2`` -> ``SB(2)``, ``pbc`` -> ``%BC``."""
    if column.startswith("sb"):
        return f"SB({column[2:]})"
    return COLUMN_NAMES.get(column, column)


@dataclass(frozen=True)
class RunPlan:
    """What to run (the config says how)."""

    dataset: str
    methods: tuple[str, ...] = ("bc", "rvs", "superb")
    iterations: tuple[int, ...] = (1, 2, 3)
    seeds: tuple[int, ...] = (0,)
    data_seed: int = 0
    data_size: int | None = None
    eval_episodes: int = 100
    eval_every: int = 0  # policy epochs between evaluations; 0: only after training
    pbc_fraction: float = 0.1

    def __post_init__(self) -> None:
        unknown = sorted(set(self.methods) - set(METHODS))
        if unknown:
            raise SuperbError(f"unknown method '{unknown[0]}' (choose from {', '.join(METHODS)})")
        if not self.methods:
            raise SuperbError("choose at least one method")
        if "superb" in self.methods and (not self.iterations or min(self.iterations) < 1):
            raise SuperbError("superb needs iteration counts >= 1, e.g. --iterations 1,2,3")
        if not self.seeds:
            raise SuperbError("choose at least one seed")
        if self.eval_episodes < 1:
            raise SuperbError(f"eval_episodes must be >= 1, got {self.eval_episodes}")
        if not 0 < self.pbc_fraction <= 1:
            raise SuperbError(f"pbc_fraction must be in (0, 1], got {self.pbc_fraction}")


def column_order(column: str) -> tuple[int, int]:
    """Sort key of the table's columns: BC, %BC, RvS, SB(1..N), then IQL."""
    order = {"bc": 0, "pbc": 1, "rvs": 2, "iql": 99}
    return (order.get(column, 3), int(column[2:]) if column.startswith("sb") else 0)


def columns(plan: RunPlan) -> list[str]:
    out = []
    for method in plan.methods:
        if method == "superb":
            out += [f"sb{n}" for n in sorted(set(plan.iterations))]
        else:
            out.append(method)
    return sorted(out, key=column_order)


# ---------------------------------------------------------------------------- logging
@dataclass
class MetricsLog:
    """Evaluation records as JSONL, CSV and (optionally) TensorBoard, rewritten atomically."""

    run_dir: Path
    records: list[dict[str, Any]] = field(default_factory=list)
    writer: Any = None

    def __post_init__(self) -> None:
        path = self.run_dir / "metrics.jsonl"
        if path.exists():
            self.records = [json.loads(line) for line in path.read_text().splitlines() if line]
        try:
            from tensorboardX import SummaryWriter

            self.writer = SummaryWriter(str(self.run_dir / "tensorboard"))
        except ImportError:
            self.writer = None

    def add(self, record: dict[str, Any]) -> None:
        self.records.append(record)
        write_text(
            self.run_dir / "metrics.jsonl",
            "".join(json.dumps(r, sort_keys=True) + "\n" for r in self.records),
        )
        keys = sorted({k for r in self.records for k in r})
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=keys)
        writer.writeheader()
        writer.writerows(self.records)
        write_text(self.run_dir / "metrics.csv", buffer.getvalue())
        if self.writer is not None:
            tag = f"seed{record['seed']}/{record['column']}"
            for key in ("score", "success", "final_distance", "return"):
                value = record.get(key)
                if isinstance(value, float) and np.isfinite(value):
                    self.writer.add_scalar(f"{tag}/{key}", value, record["epoch"])
            self.writer.flush()

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


# ---------------------------------------------------------------------------- the stages
@dataclass(frozen=True)
class Context:
    """Everything a seed's stages share."""

    plan: RunPlan
    config: SuperbConfig
    run_dir: Path
    data: Any  # Trajectories
    spec: Any  # DatasetSpec | None
    setup: Any  # LabelSetup
    progress: bool
    metrics: MetricsLog
    truth: Any = None  # (true values, start xy, true start value) for single-task mazes


def _seed_dir(ctx: Context, seed: int) -> Path:
    path = ctx.run_dir / f"seed-{seed}"
    path.mkdir(parents=True, exist_ok=True)
    return path


def configured_superb(
    data: Any,
    setup: Any,
    config: SuperbConfig,
    iterations: int,
    seed: int,
    **options: Any,
) -> Any:
    """:func:`superb.core.augment.run_superb` with a config's QRN and proposal settings, seeded from
    the run's seed the same way in ``superb run`` and ``superb augment``."""
    return run_superb(
        data,
        setup,
        config.qrn,
        iterations=iterations,
        aggregate=config.augment.aggregate,
        top_k=config.augment.top_k,
        clip_targets=config.labels.clip_targets,
        seed=stage_seed(seed, 10),
        **options,
    )


def _superb_stage(ctx: Context, seed: int, iterations: int) -> Any:
    """Labels and QRNs for iterations 0..N (reusing saved QRNs on resume)."""
    from superb.core.qrn import load_qrn, save_qrn

    folder = _seed_dir(ctx, seed)
    cfg = ctx.config

    def load_model(n: int) -> Any:
        path = folder / f"qrn-{n}.msgpack"
        return load_qrn(path) if path.exists() else None

    def save_model(n: int, model: Any) -> None:
        save_qrn(folder / f"qrn-{n}.msgpack", model, {"iteration": n, "seed": seed})

    result = configured_superb(
        ctx.data,
        ctx.setup,
        cfg,
        iterations,
        seed,
        progress=ctx.progress,
        load_model=load_model,
        save_model=save_model,
    )
    _add_diagnostics(ctx, result)
    arrays = {f"labels_{n}": labels for n, labels in enumerate(result.labels)}
    arrays["observations"] = np.asarray(ctx.data.observations)
    if ctx.truth is not None:
        arrays["true_values"] = ctx.truth[0]  # for the calibration plot
    with atomic_path(folder / "labels.npz") as tmp, tmp.open("wb") as handle:
        np.savez_compressed(handle, **arrays)
    for n, stats in enumerate(result.statistics):
        log.info("seed %d labels after iteration %d: %s", seed, n, _fmt(stats))
    return result


def _add_diagnostics(ctx: Context, result: Any) -> None:
    """Per iteration: calibration against the maze's true values, and the return model's
    estimate (the dynamic target before delta) at the task's start state."""
    from superb.core.qrn import propose_labels
    from superb.envs.diagnostics import calibration

    if ctx.truth is None:
        return
    values, start, start_value = ctx.truth
    targets = ctx.config.targets
    for n, stats in enumerate(result.statistics):
        stats.update({f"true_{k}": v for k, v in calibration(result.labels[n], values).items()})
        stats["true_value_at_start"] = start_value
        if n < len(result.models):
            estimate = propose_labels(
                result.models[n], start[None], aggregate=targets.aggregate, top_k=targets.top_k
            )
            stats["model_estimate_at_start"] = float(estimate[0])
        near = np.linalg.norm(np.asarray(ctx.data.observations)[:, :2] - start, axis=1) < 2.0
        if near.any():
            stats["best_label_near_start"] = float(result.labels[n][near].max())


def _fmt(stats: dict[str, float]) -> str:
    return ", ".join(f"{k} {v:.4g}" for k, v in stats.items())


def trajectory_scores(data: Any, setup: Any) -> tuple[np.ndarray, np.ndarray]:
    """``(trajectory id of every step, score of every trajectory)`` for %BC's ranking.

    A trajectory is one as recorded, before success states split it into episodes, and its
    score is the Monte-Carlo label (discounted return-to-go) at its first step, as CORL ranks
    whole trajectories by discounted return. Summing rewards per episode instead would rank
    the fragments a success split leaves: short timeout tails and one-step goal pieces.
    """
    from superb.core.augment import monte_carlo_labels

    labels = monte_carlo_labels(data, setup)
    starts = data.recorded_trajectory_starts[:-1]
    return data.trajectory_ids, labels[starts]


def _evaluator(ctx: Context, seed: int) -> Callable[..., dict[str, float]] | None:
    from superb.envs import registry
    from superb.envs.evaluate import evaluate_policy, summarize

    spec = ctx.spec
    if spec is None or spec.env is None:
        return None

    def run(policy: Callable[..., np.ndarray], targets: Any) -> dict[str, float]:
        results = evaluate_policy(
            policy,
            targets,
            lambda: registry.make_env(spec),
            ctx.plan.eval_episodes,
            seed=stage_seed(seed, 20) % 1_000_000,
            progress=ctx.progress,
        )
        return summarize(
            results, lambda ret, success: registry.normalized_score(spec, ret, success)
        )

    return run


def _target_rule(ctx: Context, model: Any, labels: np.ndarray | None) -> Any:
    from superb.envs.evaluate import TargetRule

    cfg = ctx.config.targets
    bounds = {"low": ctx.setup.floor, "high": ctx.setup.ceiling} if cfg.clip else {}
    if cfg.rule == "dynamic":
        return TargetRule(
            "dynamic",
            model=model,
            delta=cfg.delta,
            aggregate=cfg.aggregate,
            top_k=cfg.top_k,
            **bounds,
        )
    value = cfg.static_value if cfg.static_value is not None else float(np.max(labels))
    return TargetRule(
        "static",
        value=value + cfg.delta,
        gamma=ctx.setup.gamma,
        reward_transform=ctx.setup.reward_transform,
        **bounds,
    )


def _policy_stage(
    ctx: Context, seed: int, column: str, labels: np.ndarray | None, target_model: Any
) -> dict[str, Any]:
    """Train one column's policy with periodic evaluation; its record of evaluations."""
    from superb.agents.rvs import act, sample_actions, save_policy, train_policy
    from superb.envs.evaluate import TargetRule

    folder = _seed_dir(ctx, seed)
    done = folder / f"{column}.json"
    if done.exists():
        return json.loads(done.read_text())
    conditioned = column not in ("bc", "pbc")
    policy_config = replace(
        ctx.config.policy,
        conditioned=conditioned,
        filter_top_fraction=ctx.plan.pbc_fraction if column == "pbc" else None,
    )
    evaluate = _evaluator(ctx, seed)
    targets = _target_rule(ctx, target_model, labels) if conditioned else TargetRule("none")
    evaluations: list[dict[str, Any]] = []
    start = time.perf_counter()

    def on_epoch(epoch: int, model: Any) -> None:
        if evaluate is None:
            return
        actions = _acting(
            ctx,
            seed,
            column,
            lambda o, g: act(model, o, g),
            lambda o, g, noise: sample_actions(model, o, g, noise),
        )
        summary = evaluate(actions, targets)
        record = {"seed": seed, "column": column, "epoch": epoch, **summary}
        evaluations.append(record)
        ctx.metrics.add(record)

    epochs = policy_config.epochs
    every = ctx.plan.eval_every if 0 < ctx.plan.eval_every < epochs else epochs
    if epochs % every:
        log.warning("eval_every %d does not divide %d epochs", every, epochs)
    trajectory_ids, scores = trajectory_scores(ctx.data, ctx.setup)
    model = train_policy(
        ctx.data.observations,
        ctx.data.actions,
        labels if conditioned else None,
        policy_config,
        stage_seed(seed, 30, _column_index(column)),
        episode_ids=trajectory_ids,
        episode_returns=scores,
        progress=ctx.progress,
        on_epoch=on_epoch,
        every=every,
    )
    if not evaluations or evaluations[-1]["epoch"] != epochs:
        on_epoch(epochs, model)
    save_policy(folder / f"policy-{column}.msgpack", model, {"column": column, "seed": seed})
    record = _column_record(column, seed, evaluations, time.perf_counter() - start)
    write_text(done, json.dumps(record, indent=1, sort_keys=True))
    return record


def _acting(
    ctx: Context,
    seed: int,
    column: str,
    mean: Callable[[np.ndarray, np.ndarray | None], np.ndarray],
    sample: Callable[[np.ndarray, np.ndarray | None, np.random.Generator], np.ndarray],
) -> Callable[[np.ndarray, np.ndarray | None], np.ndarray]:
    """The action function for one evaluation under ``evaluation.actions``: ``mean``, or
    ``sample`` with a fresh generator seeded by (seed, column), so every evaluation reproduces."""
    if ctx.config.evaluation.actions == "mean":
        return mean
    noise = np.random.default_rng(stage_seed(seed, 50, _column_index(column)))
    return lambda o, g: sample(o, g, noise)


def _column_index(column: str) -> int:
    order = ["bc", "pbc", "rvs", "iql"]
    return order.index(column) if column in order else 10 + int(column[2:])


def _column_record(
    column: str, seed: int, evaluations: list[dict[str, Any]], seconds: float
) -> dict[str, Any]:
    scores = [e["score"] for e in evaluations]
    best = int(np.argmax(scores)) if scores else -1
    return {
        "column": column,
        "seed": seed,
        "last": evaluations[-1] if evaluations else None,
        "best": evaluations[best] if evaluations else None,
        "curve": evaluations,
        "seconds": seconds,
    }


def _iql_stage(ctx: Context, seed: int) -> dict[str, Any]:
    from superb.agents.iql import act as iql_act
    from superb.agents.iql import sample_actions as iql_sample
    from superb.agents.iql import save_iql, train_iql_on, with_run_discount
    from superb.envs.evaluate import TargetRule

    folder = _seed_dir(ctx, seed)
    done = folder / "iql.json"
    if done.exists():
        return json.loads(done.read_text())
    start = time.perf_counter()
    # on the dataset's transformed rewards; discount None = the labels' (quick preset)
    config = with_run_discount(ctx.config.iql, ctx.setup.gamma)
    model = train_iql_on(
        ctx.data, config, stage_seed(seed, 40), rewards=ctx.setup.rewards, progress=ctx.progress
    )
    save_iql(folder / "policy-iql.msgpack", model, {"column": "iql", "seed": seed})
    evaluations = []
    evaluate = _evaluator(ctx, seed)
    if evaluate is not None:
        actions = _acting(
            ctx,
            seed,
            "iql",
            lambda o, g: iql_act(model, o),
            lambda o, g, noise: iql_sample(model, o, noise),
        )
        summary = evaluate(actions, TargetRule("none"))
        record = {"seed": seed, "column": "iql", "epoch": config.steps, **summary}
        evaluations.append(record)
        ctx.metrics.add(record)
    result = _column_record("iql", seed, evaluations, time.perf_counter() - start)
    write_text(done, json.dumps(result, indent=1, sort_keys=True))
    return result


# ---------------------------------------------------------------------------- the run
def new_run_dir(root: Path, dataset: str) -> Path:
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in Path(dataset).name)
    path = root / f"{stamp}-{safe}"
    suffix = 1
    while path.exists():
        suffix += 1
        path = root / f"{stamp}-{safe}-{suffix}"
    path.mkdir(parents=True)
    return path


def save_run_config(run_dir: Path, plan: RunPlan, config: SuperbConfig) -> None:
    payload = {"plan": asdict(plan), "config": config_to_dict(config)}
    write_text(run_dir / "config.json", json.dumps(payload, indent=1, sort_keys=True))


def load_run_config(run_dir: Path) -> tuple[RunPlan, SuperbConfig]:
    path = run_dir / "config.json"
    try:
        payload = json.loads(path.read_text())
        plan_fields = payload["plan"]
        for key in ("methods", "iterations", "seeds"):
            plan_fields[key] = tuple(plan_fields[key])
        return RunPlan(**plan_fields), config_from_dict(payload["config"])
    except FileNotFoundError:
        raise SuperbError(f"{path}: no such file: not a run directory") from None
    except (KeyError, TypeError, json.JSONDecodeError) as error:
        raise SuperbError(f"{path}: not a valid run config ({error})") from None


def resolve_labels(config: SuperbConfig, spec: Any, data: Any) -> Any:
    """The label setup: the config's choices, else the dataset's registry defaults."""
    labels = config.labels
    gamma = labels.gamma if labels.gamma is not None else (spec.gamma if spec else 0.99)
    transform = labels.reward_transform
    if transform == "auto":
        transform = spec.reward_transform if spec else "identity"
    return label_setup(
        data, gamma=gamma, reward_transform=transform, end_rule=labels.end_rule, floor=labels.floor
    )


def run_experiment(
    plan: RunPlan,
    config: SuperbConfig,
    run_dir: Path,
    *,
    progress: bool = True,
) -> dict[str, Any]:
    """Run (or resume) every seed and column of ``plan`` in ``run_dir``; the results."""
    from superb.envs import registry

    start = time.perf_counter()
    save_run_config(run_dir, plan, config)
    data, spec = registry.load(
        plan.dataset, size=plan.data_size, seed=plan.data_seed, progress=progress
    )
    setup = resolve_labels(config, spec, data)
    from superb.envs.diagnostics import task_true_values

    truth = task_true_values(data, spec, setup.gamma) if spec is not None else None
    metrics = MetricsLog(run_dir)
    cols = columns(plan)
    records: dict[str, dict[int, dict[str, Any]]] = {c: {} for c in cols}
    label_stats: dict[int, list[dict[str, float]]] = {}
    try:
        for seed in plan.seeds:
            ctx = Context(plan, config, run_dir, data, spec, setup, progress, metrics, truth)
            need_labels = any(c == "rvs" or c.startswith("sb") for c in cols)
            result = None
            if need_labels:
                top = max((int(c[2:]) for c in cols if c.startswith("sb")), default=0)
                result = _superb_stage(ctx, seed, top)
                label_stats[seed] = list(result.statistics)
            for column in cols:
                log.info("seed %d: %s", seed, column_name(column))
                if column == "iql":
                    records[column][seed] = _iql_stage(ctx, seed)
                elif column in ("bc", "pbc"):
                    records[column][seed] = _policy_stage(ctx, seed, column, None, None)
                else:
                    n = 0 if column == "rvs" else int(column[2:])
                    assert result is not None
                    records[column][seed] = _policy_stage(
                        ctx, seed, column, result.labels[n], result.models[n]
                    )
    finally:
        metrics.close()
    results = {
        "dataset": plan.dataset,
        "dataset_info": dict(data.metadata),
        "score": spec.score if spec is not None else None,
        "evaluated": spec is not None and spec.env is not None,
        "columns": cols,
        "seeds": list(plan.seeds),
        "eval_episodes": plan.eval_episodes,
        "eval_actions": config.evaluation.actions,
        "records": {c: [records[c][s] for s in plan.seeds] for c in cols},
        "label_statistics": {str(s): v for s, v in label_stats.items()},
        "gamma": setup.gamma,
        "floor": setup.floor,
        "wall_seconds": time.perf_counter() - start,
    }
    write_text(run_dir / "results.json", json.dumps(results, indent=1, sort_keys=True))
    from superb.pipeline.report import diagnostics_table, results_table

    diagnostics = diagnostics_table(results)
    text = results_table([results]) + ("\n\n" + diagnostics if diagnostics else "")
    write_text(run_dir / "results.md", text + "\n")
    return results
