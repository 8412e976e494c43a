"""The main job: dataset -> labels (Monte-Carlo or SUPERB) -> policies -> evaluation -> results.

One run trains, for every seed, every requested column (:mod:`superb.pipeline.columns`):
``BC``, ``%BC`` (filtered BC), ``RvS`` (Monte-Carlo labels), ``SB(n)`` for each requested
iteration count, the Table-2 ablations of SUPERB, and ``IQL``. Shared work is shared: one
SUPERB run with the largest ``n`` gives every SB(n) its labels, and the QRN trained on
``labels[n]`` is both iteration ``n + 1``'s proposer and SB(n)'s target model
(``models[0]`` serves RvS's dynamic targets).

Run directory (every file written atomically but the appended ``metrics.jsonl``)::

    config.json        the resolved plan and config and their digest (what --resume reads)
    metrics.jsonl      one record per evaluation (kind eval) and per training interval (kind
                       train: QRN, policy and IQL losses); metrics.csv the evaluations
    tensorboard/       the same scalars as TensorBoard events (when tensorboardX is installed)
    seed-S/qrn-N.msgpack, seed-S/policy-COLUMN.msgpack   checkpoints
    seed-S/labels.npz  the label of every step after every iteration, the observations (with
                       a time-aware return model also each state's step in its episode) and,
                       for the single-task mazes, every state's true value
    seed-S/COLUMN.json the column's evaluations (a finished stage; resume skips it)
    data.json          the data the run trains on (its fingerprint; resume refuses other data)
    results.json, results.md

A killed run resumes from its last finished stage (a QRN fit, a policy with its evaluations):
every stage is deterministic given the seed, so the results equal an uninterrupted run's.
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from superb.common import jsonio
from superb.common.atomic import write_text
from superb.core.augment import LabelSetup, SuperbResult
from superb.core.stopping import StoppingRule, choose_iterations
from superb.pipeline.checks import check_inputs
from superb.pipeline.columns import AUTO_KEY, Column
from superb.pipeline.config import SuperbConfig, config_to_dict
from superb.pipeline.metrics import MetricsLog
from superb.pipeline.plan import RunPlan
from superb.pipeline.results import auto_table, diagnostics_table, results_table
from superb.pipeline.rundir import bind_data, run_lock, save_run_config
from superb.pipeline.stages import Context, dt_stage, policy_stage, superb_stage, value_stage

if TYPE_CHECKING:
    from superb.data.trajectories import Trajectories
    from superb.envs.diagnostics import TaskTruth
    from superb.envs.registry import DatasetSpec

__all__ = ["Inputs", "data_identity", "prepare_inputs", "run_experiment"]

log = logging.getLogger("superb")


@dataclass(frozen=True)
class Inputs:
    """A run's validated inputs: the dataset, its registry entry and its label setup."""

    data: Trajectories
    spec: DatasetSpec | None
    setup: LabelSetup
    truth: TaskTruth | None  # the single-task mazes' true values


def prepare_inputs(
    plan: RunPlan, config: SuperbConfig, *, progress: bool = True, truth: bool = True
) -> Inputs:
    """Load (or generate) the dataset and check it against the plan and config
    (:func:`superb.pipeline.checks.check_inputs`); every input error surfaces here, before
    anything is written. ``truth=False`` skips the mazes' true values (diagnostics of
    training, which an evaluation of trained policies does not need)."""
    from superb.envs import datasets
    from superb.envs.diagnostics import task_true_values
    from superb.pipeline.checks import check_dataset_available

    check_dataset_available(plan.dataset, plan.data_size, plan.data_seed)
    data, spec = datasets.load(
        plan.dataset, size=plan.data_size, seed=plan.data_seed, progress=progress
    )
    setup = check_inputs(plan, config, data, spec)
    values = task_true_values(data, spec, setup.gamma) if truth and spec is not None else None
    return Inputs(data, spec, setup, values)


def _portable_source(metadata: dict[str, Any]) -> dict[str, str]:
    """The data's file as results.json records it: ``$SUPERB_DATA/...`` for the data folder,
    so that a committed record names no folder of the machine that ran it."""
    from superb.envs.registry import portable_path

    source = metadata.get("source")
    return {"source": portable_path(source)} if source else {}


def data_identity(plan: RunPlan, inputs: Inputs, fingerprint: str) -> dict[str, Any]:
    """What :func:`superb.pipeline.rundir.bind_data` records of the run's data."""
    return {
        "dataset": plan.dataset,
        "generated": inputs.spec is not None and inputs.spec.origin == "generated",
        "data_size": plan.data_size,
        "data_seed": plan.data_seed,
        "fingerprint": fingerprint,
        "source": inputs.data.metadata.get("source"),
    }


def _label_runs(ctx: Context, seed: int, cols: list[Column]) -> dict[str, SuperbResult]:
    """One SUPERB run per label source the columns need, to the largest iteration count:
    ``""`` (RvS, SB(n) and its keep-original and static variants) and ``"undiscounted"``.
    With SB(auto) the run stops once its rule has chosen and every fixed SB(n) has labels."""
    runs = {}
    for source in sorted({c.label_source for c in cols if c.needs_superb}):
        conditioned = [c for c in cols if c.needs_superb and c.label_source == source]
        top = max(c.label_iteration for c in conditioned)
        stop = None
        if auto := [c for c in conditioned if c.kind == "auto"]:
            fixed = max((c.label_iteration for c in conditioned if c.kind != "auto"), default=0)
            rule = ctx.config.augment.stopping_rule(auto[0].n)

            def stop(
                labels: tuple[np.ndarray, ...], rule: StoppingRule = rule, fixed: int = fixed
            ) -> bool:
                return len(labels) - 1 >= fixed and choose_iterations(labels, rule).decided

        runs[source] = superb_stage(ctx, seed, top, source, stop=stop)
    return runs


def _auto_record(
    ctx: Context,
    seed: int,
    column: Column,
    superb: SuperbResult,
    records: dict[str, dict[int, dict[str, Any]]],
) -> dict[str, Any]:
    """SB(auto) for one seed: the rule's N from the labels, then SB(N)'s record (trained here
    unless the run has the column SB(N) too: the same policy, so it is not trained twice)."""
    choice = choose_iterations(superb.labels, ctx.config.augment.stopping_rule(column.n))
    chosen = Column("sb", choice.iterations)
    record = records.get(chosen.key, {}).get(seed)
    if record is None:
        record = policy_stage(ctx, seed, chosen, superb)
    log.info("seed %d: SB(auto) chose %d iterations (%s)", seed, choice.iterations, choice.reason)
    return {**record, "column": column.key, "auto": choice.to_json()}


def run_experiment(
    plan: RunPlan,
    config: SuperbConfig,
    run_dir: Path,
    *,
    inputs: Inputs | None = None,
    progress: bool = True,
    logger: str = "tensorboard",
) -> dict[str, Any]:
    """Run (or resume) every seed and column of ``plan`` in ``run_dir``; the results.

    ``logger="wandb"`` also sends the scalars and the config to Weights & Biases (offline).
    The run holds ``run_dir``'s lock (:func:`superb.pipeline.rundir.run_lock`) meanwhile.
    """
    with run_lock(run_dir):
        return _run_locked(plan, config, run_dir, inputs, progress, logger)


def _run_locked(
    plan: RunPlan,
    config: SuperbConfig,
    run_dir: Path,
    inputs: Inputs | None,
    progress: bool,
    logger: str,
) -> dict[str, Any]:
    start = time.perf_counter()
    inputs = inputs or prepare_inputs(plan, config, progress=progress)
    fingerprint = inputs.data.fingerprint()
    bind_data(run_dir, data_identity(plan, inputs, fingerprint))  # resume: the same data
    save_run_config(run_dir, plan, config)
    run_config = {"plan": asdict(plan), **config_to_dict(config)}
    metrics = MetricsLog(run_dir, logger=logger, config=run_config)
    cols = plan.columns
    records: dict[str, dict[int, dict[str, Any]]] = {c.key: {} for c in cols}
    label_stats: dict[int, list[dict[str, float]]] = {}
    try:
        for seed in plan.seeds:
            ctx = Context(
                plan,
                config,
                run_dir,
                inputs.data,
                inputs.spec,
                inputs.setup,
                progress,
                metrics,
                inputs.truth,
            )
            runs = _label_runs(ctx, seed, cols)
            if "" in runs:
                label_stats[seed] = list(runs[""].statistics)
            for column in cols:
                log.info("seed %d: %s", seed, column.name)
                if column.kind in ("iql", "cql"):
                    records[column.key][seed] = value_stage(ctx, seed, column.kind)
                elif column.kind == "auto":
                    superb = runs[column.label_source]
                    records[column.key][seed] = _auto_record(ctx, seed, column, superb, records)
                elif column.kind in ("dt", "dtsb"):
                    superb = runs[column.label_source]
                    records[column.key][seed] = dt_stage(ctx, seed, column, superb)
                else:
                    superb = runs[column.label_source] if column.needs_superb else None
                    records[column.key][seed] = policy_stage(ctx, seed, column, superb)
    finally:
        metrics.close()
    spec, data = inputs.spec, inputs.data
    results = {
        "dataset": plan.dataset,
        "dataset_info": {
            **data.metadata,
            **_portable_source(data.metadata),
            "fingerprint": fingerprint,
        },
        "data_seed": plan.data_seed,
        "score": spec.score if spec is not None else None,
        "evaluated": spec is not None and spec.env is not None,
        "columns": [c.key for c in cols],
        "seeds": list(plan.seeds),
        "eval_episodes": plan.eval_episodes,
        "eval_actions": config.evaluation.actions,
        "records": {c.key: [records[c.key][s] for s in plan.seeds] for c in cols},
        "label_statistics": {str(s): v for s, v in label_stats.items()},
        "auto_iterations": {
            str(s): records[AUTO_KEY][s]["auto"] for s in plan.seeds if AUTO_KEY in records
        },
        "gamma": inputs.setup.gamma,
        "floor": inputs.setup.floor,
        "wall_seconds": time.perf_counter() - start,
    }
    write_text(run_dir / "results.json", jsonio.dumps(results, indent=1))
    extras = [text for text in (auto_table(results), diagnostics_table(results)) if text]
    table = "\n\n".join([results_table([results]), *extras])
    write_text(run_dir / "results.md", table + "\n")
    return results
