"""The stages of ``superb run`` for one seed: labels, one policy per column, evaluation.

Every stage writes its outputs into ``seed-S/`` of the run directory and is skipped on resume
when its record exists and its checkpoint verifies; a damaged checkpoint is trained again. A
model stopped while it trains (a return model, a policy, DT, IQL or CQL) continues from the
training state it saves every :data:`TRAINING_SAVE_EVERY_S` seconds (``training-<name>.msgpack``).
Every stage is deterministic given the seed, so a resumed run ends with an uninterrupted
run's results.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

import numpy as np

from superb.common import jsonio
from superb.common.atomic import atomic_path, write_text
from superb.common.resumable import TrainingCheckpoint
from superb.common.seeding import stage_seed
from superb.core.augment import LabelSetup, SuperbResult, label_setup, run_superb
from superb.core.targets import TargetRule
from superb.errors import DataError
from superb.pipeline.checks import corl_target_return, match_windows, matches_dt_targets
from superb.pipeline.columns import Column
from superb.pipeline.config import SuperbConfig, TargetConfig
from superb.pipeline.metrics import MetricsLog
from superb.pipeline.plan import RunPlan

if TYPE_CHECKING:
    from superb.agents.cql import CQLConfig, CQLModel
    from superb.agents.dt import DTModel
    from superb.agents.iql import IQLConfig, IQLModel
    from superb.agents.rvs import PolicyModel
    from superb.core.qrn import QRNModel
    from superb.data.trajectories import Trajectories
    from superb.envs.diagnostics import TaskTruth
    from superb.envs.evaluate import Targets
    from superb.envs.registry import DatasetSpec

__all__ = [
    "Context",
    "column_targets",
    "configured_superb",
    "dt_stage",
    "evaluator",
    "policy_actions",
    "policy_stage",
    "rvsr_labels_and_target",
    "superb_stage",
    "target_rule",
    "trajectory_scores",
    "undiscounted_setup",
    "value_actions",
    "value_stage",
]

log = logging.getLogger("superb")

TRAINING_SAVE_EVERY_S = 120.0  # seconds between saves of a column's training state

T = TypeVar("T")


class ModelConfig(Protocol):
    """A learner's config, as a training checkpoint's fingerprint reads it."""

    def to_json(self) -> dict[str, Any]: ...


@dataclass(frozen=True)
class Context:
    """Everything a seed's stages share."""

    plan: RunPlan
    config: SuperbConfig
    run_dir: Path
    data: Trajectories
    spec: DatasetSpec | None
    setup: LabelSetup
    progress: bool
    metrics: MetricsLog
    truth: TaskTruth | None = None  # the single-task mazes' true values


def _seed_dir(ctx: Context, seed: int) -> Path:
    path = ctx.run_dir / f"seed-{seed}"
    path.mkdir(parents=True, exist_ok=True)
    return path


def _train_logger(ctx: Context, seed: int, column: str) -> Callable[[int, dict[str, float]], None]:
    """A callback that logs one training record (``kind: train``) per call."""

    def record(step: int, info: dict[str, float]) -> None:
        values = {k: float(v) for k, v in info.items()}
        ctx.metrics.add({"kind": "train", "seed": seed, "column": column, "step": step, **values})

    return record


# ---------------------------------------------------------------------------- labels
def undiscounted_setup(data: Trajectories) -> LabelSetup:
    """Table 2's "no reward transform and discounting": the stored rewards, gamma 1, the
    paper's end-of-episode rule (gamma 1 has no finite floor to bootstrap with)."""
    return label_setup(data, gamma=1.0, reward_transform="identity", end_rule="paper")


def configured_superb(
    data: Trajectories,
    setup: LabelSetup,
    config: SuperbConfig,
    iterations: int,
    seed: int,
    **options: Any,
) -> SuperbResult:
    """:func:`superb.core.augment.run_superb` with a config's QRN and proposal settings, seeded
    from the run's seed the same way in ``superb run`` and ``superb augment``."""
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


class _Stopwatch:
    """The seconds a column's training took over all the sittings it took: a continued
    training adds the seconds its saved state had recorded (work done after a stopped
    sitting's last save is counted once, when it is done again)."""

    def __init__(self) -> None:
        self.before = 0.0
        self.start = time.perf_counter()

    def seconds(self) -> float:
        return self.before + time.perf_counter() - self.start


def _training_checkpoint(
    ctx: Context,
    seed: int,
    name: str,
    config: ModelConfig,
    stopwatch: _Stopwatch | None = None,
    save_notes: Callable[[], Any] | None = None,
    load_notes: Callable[[Any], None] | None = None,
) -> TrainingCheckpoint:
    """Where model ``name`` (a column's key, or ``qrn-N``) of seed ``seed`` keeps its training
    state while it trains, so that a stopped run continues mid-fit (``training-<name>.msgpack``,
    removed once the model is saved). The state keeps ``stopwatch``'s seconds so far and
    ``save_notes()``; a continued training gives them back (``load_notes(notes)``)."""
    fingerprint = {
        "model": name,
        "seed": seed,
        "config": config.to_json(),
        "transitions": int(ctx.data.num_steps),
    }
    path = _seed_dir(ctx, seed) / f"training-{name}.msgpack"

    def save() -> dict[str, Any]:
        return {
            "seconds": stopwatch.seconds() if stopwatch is not None else None,
            "notes": save_notes() if save_notes is not None else None,
        }

    def load(saved: Any) -> None:
        if not (isinstance(saved, dict) and set(saved) == {"seconds", "notes"}):
            saved = {"seconds": None, "notes": saved}  # a state saved without its seconds
        if stopwatch is not None and saved["seconds"] is not None:
            stopwatch.before = float(saved["seconds"])
        if load_notes is not None:
            load_notes(saved["notes"])

    return TrainingCheckpoint(
        path, fingerprint, every_s=TRAINING_SAVE_EVERY_S, save_notes=save, load_notes=load
    )


def _verified(path: Path, load: Callable[[Path], T]) -> T | None:
    """The checkpoint at ``path`` when it exists and loads; None (and the file removed, with a
    warning) when it is damaged, so that its stage is run again."""
    if not path.exists():
        return None
    try:
        return load(path)
    except DataError as error:
        log.warning("%s: damaged checkpoint (%s): training it again", path, error.problem)
        path.unlink()
        return None


def superb_stage(
    ctx: Context,
    seed: int,
    iterations: int,
    variant: str = "",
    stop: Callable[[tuple[np.ndarray, ...]], bool] | None = None,
) -> SuperbResult:
    """Labels and QRNs for iterations 0..N (reusing verified QRN checkpoints on resume);
    ``stop(labels)`` may end it sooner (``--iterations auto``, see :func:`run_superb`).

    ``variant="undiscounted"`` is Table 2's ablation: its own run on :func:`undiscounted_setup`,
    with its files named ``qrn-undiscounted-N.msgpack`` and ``labels-undiscounted.npz``.
    """
    from superb.core.qrn import load_qrn, save_qrn

    folder = _seed_dir(ctx, seed)
    prefix = f"qrn-{variant}-" if variant else "qrn-"
    setup = undiscounted_setup(ctx.data) if variant == "undiscounted" else ctx.setup

    def load_model(n: int) -> QRNModel | None:
        model = _verified(folder / f"{prefix}{n}.msgpack", load_qrn)
        if model is None:  # to be fitted: drop what a killed fit logged
            ctx.metrics.discard(seed, f"{prefix}{n}")
        return model

    def checkpoint_for(n: int) -> TrainingCheckpoint:
        return _training_checkpoint(ctx, seed, f"{prefix}{n}", ctx.config.qrn)

    def save_model(n: int, model: QRNModel) -> None:
        save_qrn(folder / f"{prefix}{n}.msgpack", model, {"iteration": n, "seed": seed})
        checkpoint_for(n).discard()

    def log_fit(n: int, epoch: int, info: dict[str, float]) -> None:
        _train_logger(ctx, seed, f"{prefix}{n}")(epoch, info)

    result = configured_superb(
        ctx.data,
        setup,
        ctx.config,
        iterations,
        seed,
        progress=ctx.progress,
        load_model=load_model,
        save_model=save_model,
        log=log_fit,
        stop=stop,
        checkpoint_for=checkpoint_for,
    )
    if not variant:
        _add_diagnostics(ctx, result)
    arrays = {f"labels_{n}": labels for n, labels in enumerate(result.labels)}
    arrays["observations"] = np.asarray(ctx.data.observations)
    if ctx.config.qrn.time_limit is not None:  # what a time-aware model reads beside them
        arrays["steps"] = np.asarray(ctx.data.steps_in_trajectory)
    if ctx.truth is not None and not variant:
        arrays["true_values"] = ctx.truth[0]  # for the calibration plot
    name = f"labels-{variant}.npz" if variant else "labels.npz"
    with atomic_path(folder / name) as tmp, tmp.open("wb") as handle:
        np.savez_compressed(handle, **arrays)
    for n, stats in enumerate(result.statistics):
        log.info("seed %d %slabels after iteration %d: %s", seed, variant, n, _fmt(stats))
    return result


def _add_diagnostics(ctx: Context, result: SuperbResult) -> None:
    """Per iteration: calibration against the maze's true values, and the return model's
    estimate (the dynamic target before delta) at the task's start state."""
    from superb.core.qrn import propose_labels
    from superb.envs.diagnostics import calibration

    if ctx.truth is None:
        return
    values, start, start_value, start_observation = ctx.truth
    targets = ctx.config.targets
    for n, stats in enumerate(result.statistics):
        stats.update({f"true_{k}": v for k, v in calibration(result.labels[n], values).items()})
        stats["true_value_at_start"] = start_value
        if n < len(result.models):
            estimate = propose_labels(
                result.models[n],
                start_observation[None],
                aggregate=targets.aggregate,
                top_k=targets.top_k,
                steps=np.zeros(1),  # at the reset
            )
            stats["model_estimate_at_start"] = float(estimate[0])
        near = np.linalg.norm(np.asarray(ctx.data.observations)[:, :2] - start, axis=1) < 2.0
        if near.any():
            stats["best_label_near_start"] = float(result.labels[n][near].max())


def _fmt(stats: dict[str, float]) -> str:
    return ", ".join(f"{k} {v:.4g}" for k, v in stats.items())


def trajectory_scores(data: Trajectories, setup: LabelSetup) -> tuple[np.ndarray, np.ndarray]:
    """``(trajectory id of every step, score of every trajectory)`` for %BC's ranking.

    A trajectory is one as recorded, before success states split it into episodes (a D4RL
    AntMaze file's goal terminals included: :func:`superb.data.d4rl_hdf5.read_d4rl` restores
    its 1000-step recordings), and its score is the Monte-Carlo label (discounted
    return-to-go) at its first step, as CORL ranks whole trajectories by discounted return.
    With success states terminal that label stops at the first success, so goal-reaching
    recordings rank by how soon they reach the goal, ahead of every one that never does.
    Ranking the episodes instead would put the pieces a success split leaves on top: one-step
    goal pieces and short timeout tails (docs/usage.md#table-2s-ablations-and-bc).
    """
    from superb.core.augment import monte_carlo_labels

    labels = monte_carlo_labels(data, setup)
    starts = data.recorded_trajectory_starts[:-1]
    return data.trajectory_ids, labels[starts]


# ---------------------------------------------------------------------------- evaluation
def evaluator(
    spec: DatasetSpec | None, episodes: int, seed: int, progress: bool = False
) -> Callable[..., dict[str, float]] | None:
    """``run(policy, targets)``: the summary of ``episodes`` episodes in the dataset's env,
    whose env seeds come from the training ``seed`` (every evaluation of a seed meets the same
    episodes); None when the dataset has no env."""
    from superb.envs.evaluate import evaluate_policy, summarize
    from superb.envs.make import make_env
    from superb.envs.scoring import normalized_score

    if spec is None or spec.env is None:
        return None

    def run(policy: Callable[..., np.ndarray], targets: Targets) -> dict[str, float]:
        results = evaluate_policy(
            policy,
            targets,
            lambda env_seed: make_env(spec, seed=env_seed),
            episodes,
            seed=stage_seed(seed, 20) % 1_000_000,
            progress=progress,
        )
        return summarize(results, lambda ret, success: normalized_score(spec, ret, success))

    return run


def _evaluator(ctx: Context, seed: int) -> Callable[..., dict[str, float]] | None:
    return evaluator(ctx.spec, ctx.plan.eval_episodes, seed, ctx.progress)


def target_rule(
    cfg: TargetConfig,
    setup: LabelSetup,
    model: QRNModel | None,
    labels: np.ndarray | None = None,
    static: bool = False,
) -> TargetRule:
    """The evaluation's target rule for a column conditioned on ``labels``, which the return
    model ``model`` was fitted to: dynamic (from ``model``) or, when ``static`` or configured
    so, the labels' largest value (needs ``labels``) decremented by each reward. Targets are
    clipped to the feasible returns with ``clip`` and kept at most the labels' largest with
    ``label_cap``."""
    bounds = {"low": setup.floor, "high": setup.ceiling} if cfg.clip else {}
    if cfg.label_cap:
        if labels is None:
            raise ValueError("targets.label_cap needs the labels")
        bounds["high"] = min(bounds.get("high", np.inf), float(np.max(labels)))
    if cfg.rule == "dynamic" and not static:
        return TargetRule(
            "dynamic",
            model=model,
            delta=cfg.delta,
            aggregate=cfg.aggregate,
            top_k=cfg.top_k,
            **bounds,
        )
    if cfg.static_value is not None:
        value = cfg.static_value
    elif labels is not None:
        value = float(np.max(labels))
    else:
        raise ValueError("a static target rule needs the labels or targets.static_value")
    return TargetRule(
        "static",
        value=value + cfg.delta,
        gamma=setup.gamma,
        reward_transform=setup.reward_transform,
        **bounds,
    )


def column_targets(
    cfg: TargetConfig,
    column: Column,
    setup: LabelSetup,
    model: QRNModel,
    labels: np.ndarray,
    dataset: str,
    *,
    dt_model: DTModel | None = None,
    data: Trajectories | None = None,
) -> TargetRule:
    """The target rule of a column conditioned on SUPERB's ``labels`` (RvS, SB(n), DT,
    DT-SB(n)): :func:`target_rule`, static for the ``superb-static`` variant; for the ``dt``
    column under ``targets.dt_rule=corl`` CORL's fixed target return of ``dataset``'s env,
    decremented by each reward (:func:`~superb.pipeline.checks.check_dt_targets` has checked
    that it applies); for a DT column under the match rule
    (:func:`~superb.pipeline.checks.matches_dt_targets`) the static rule started at
    the candidate target at which its trained ``dt_model`` best repeats the openings of
    ``data``'s best episodes (:mod:`superb.pipeline.dt_match`)."""
    if matches_dt_targets(cfg, column):
        if dt_model is None or data is None:
            raise ValueError(f"{column.key}: the match rule needs the trained DT and the data")
        from superb.pipeline import dt_match

        static = target_rule(cfg, setup, model, labels, static=True)
        windows = match_windows(column, data, dt_model.config.context)
        found = dt_match.match_start_target(
            dt_model, windows, static, dt_match.candidate_targets(labels)
        )
        return replace(static, value=found.target)
    if column.kind == "dt" and cfg.dt_rule == "corl":
        return TargetRule("static", value=corl_target_return(dataset))
    return target_rule(cfg, setup, model, labels, static=column.variant == "static")


def _run_targets(
    ctx: Context, column: Column, superb: SuperbResult, dt_model: DTModel | None = None
) -> TargetRule:
    """:func:`column_targets` of a column of this run, on its SUPERB run's labels and model
    (and, for a DT column, its trained ``dt_model``)."""
    n = column.label_iteration
    return column_targets(
        ctx.config.targets,
        column,
        superb.setup,
        superb.models[n],
        superb.labels[n],
        ctx.plan.dataset,
        dt_model=dt_model,
        data=ctx.data,
    )


def _acting(
    actions: str,
    seed: int,
    column: Column,
    mean: Callable[[np.ndarray, np.ndarray | None], np.ndarray],
    sample: Callable[[np.ndarray, np.ndarray | None, np.random.Generator], np.ndarray],
) -> Callable[[np.ndarray, np.ndarray | None], np.ndarray]:
    """The action function for one evaluation under ``evaluation.actions``: ``mean``, or
    ``sample`` with a fresh generator seeded by (seed, column), so every evaluation reproduces."""
    if actions == "mean":
        return mean
    noise = np.random.default_rng(stage_seed(seed, 50, column.seed_index))
    return lambda o, g: sample(o, g, noise)


def policy_actions(
    actions: str, seed: int, column: Column, model: PolicyModel
) -> Callable[[np.ndarray, np.ndarray | None], np.ndarray]:
    """An RvS-family policy's action function for one evaluation (see :func:`_acting`)."""
    from superb.agents.rvs import act, sample_actions

    return _acting(
        actions,
        seed,
        column,
        lambda o, g: act(model, o, g),
        lambda o, g, noise: sample_actions(model, o, g, noise),
    )


def value_actions(
    actions: str, seed: int, column: Column, agent: ModuleType, model: IQLModel | CQLModel
) -> Callable[[np.ndarray, np.ndarray | None], np.ndarray]:
    """An IQL or CQL (``agent``'s module) policy's action function; it reads no target."""
    return _acting(
        actions,
        seed,
        column,
        lambda o, g: agent.act(model, o),
        lambda o, g, noise: agent.sample_actions(model, o, noise),
    )


def _column_record(
    column: Column, seed: int, evaluations: list[dict[str, Any]], seconds: float
) -> dict[str, Any]:
    """The finished column's record: every evaluation, the last, and the best by score (the
    best is checkpoint selection on the test score: reported beside the last, never alone)."""
    scores = [e["score"] for e in evaluations]
    best = int(np.argmax(scores)) if scores else -1
    return {
        "column": column.key,
        "seed": seed,
        "last": evaluations[-1] if evaluations else None,
        "best": evaluations[best] if evaluations else None,
        "curve": evaluations,
        "seconds": seconds,
    }


def _finished(
    ctx: Context, seed: int, column: Column, load: Callable[[Path], object]
) -> dict[str, Any] | None:
    """The record of a finished column whose checkpoint verifies; None otherwise, after
    dropping whatever a killed attempt logged, so that the column runs again from scratch."""
    folder = _seed_dir(ctx, seed)
    done = folder / f"{column.key}.json"
    if done.exists() and _verified(folder / f"policy-{column.key}.msgpack", load) is not None:
        return json.loads(done.read_text(encoding="utf-8"))
    done.unlink(missing_ok=True)
    ctx.metrics.discard(seed, column.key)
    return None


# ---------------------------------------------------------------------------- the columns
def policy_stage(
    ctx: Context, seed: int, column: Column, superb: SuperbResult | None
) -> dict[str, Any]:
    """Train one RvS-family column (BC, %BC, RvS-R, RvS, SB(n) and its variants) with periodic
    evaluation; its record of evaluations."""
    from superb.agents.rvs import load_policy, save_policy, train_policy
    from superb.core.augment import policy_training_labels
    from superb.envs.evaluate import NO_TARGETS

    if (record := _finished(ctx, seed, column, load_policy)) is not None:
        return record
    folder = _seed_dir(ctx, seed)
    policy_config = replace(
        ctx.config.policy,
        conditioned=column.conditioned,
        filter_top_fraction=ctx.plan.pbc_fraction if column.kind == "pbc" else None,
        normalize_inputs=ctx.config.policy.normalize_inputs and column.kind != "rvsr",
    )
    evaluate = _evaluator(ctx, seed)
    steps = np.arange(ctx.data.num_steps)
    labels = None
    targets: Targets = NO_TARGETS
    if column.kind == "rvsr":
        labels, targets = rvsr_labels_and_target(ctx.data, ctx.spec, ctx.config.targets)
    elif column.conditioned:
        assert superb is not None
        keep = column.variant == "keep-original" or ctx.config.augment.keep_original
        steps, labels = policy_training_labels(superb, column.label_iteration, keep)
        targets = _run_targets(ctx, column, superb)
    evaluations: list[dict[str, Any]] = []
    stopwatch = _Stopwatch()

    def on_epoch(epoch: int, model: PolicyModel) -> None:
        if evaluate is None:
            return
        actions = policy_actions(ctx.config.evaluation.actions, seed, column, model)
        summary = evaluate(actions, targets)
        record = {"seed": seed, "column": column.key, "epoch": epoch, **summary}
        evaluations.append(record)
        ctx.metrics.add(record)

    epochs = policy_config.epochs
    every = ctx.plan.eval_every if 0 < ctx.plan.eval_every < epochs else epochs
    if epochs % every:
        log.warning("eval_every %d does not divide %d epochs", every, epochs)

    def restore_evaluations(saved: list[dict[str, Any]] | None) -> None:
        for record in saved or []:
            evaluations.append(record)
            ctx.metrics.add(record)

    checkpoint = _training_checkpoint(
        ctx,
        seed,
        column.key,
        policy_config,
        stopwatch,
        save_notes=lambda: json.loads(jsonio.dumps(evaluations)),
        load_notes=restore_evaluations,
    )
    ranking: dict[str, np.ndarray] = {}
    if column.kind == "pbc":  # unconditioned: every step once, in order
        ids, scores = trajectory_scores(ctx.data, ctx.setup)
        ranking = {"trajectory_ids": ids, "trajectory_scores": scores}
    model = train_policy(
        ctx.data.observations[steps],
        ctx.data.actions[steps],
        labels,
        policy_config,
        stage_seed(seed, 30, column.seed_index),
        **ranking,
        progress=ctx.progress,
        on_epoch=on_epoch,
        every=every,
        log=_train_logger(ctx, seed, column.key),
        checkpoint=checkpoint,
    )
    if not evaluations or evaluations[-1]["epoch"] != epochs:
        on_epoch(epochs, model)
    save_policy(
        folder / f"policy-{column.key}.msgpack", model, {"column": column.key, "seed": seed}
    )
    checkpoint.discard()
    record = _column_record(column, seed, evaluations, stopwatch.seconds())
    write_text(folder / f"{column.key}.json", jsonio.dumps(record, indent=1))
    ctx.metrics.flush()
    return record


def dt_stage(ctx: Context, seed: int, column: Column, superb: SuperbResult) -> dict[str, Any]:
    """Train a Decision Transformer column: ``dt`` on the Monte-Carlo labels, ``dt-sbN`` on
    SB(N)'s, each evaluated with the target rule of the RvS column on the same labels (the
    dynamic targets of that iteration's return model, or the static rule; ``dt`` under
    ``targets.dt_rule=corl`` from CORL's fixed return; under the match rules from the target
    the trained DT reads best, :func:`column_targets`). DT's actions are
    deterministic (its tanh head; ``evaluation.actions`` does not apply), and it is evaluated
    once, after its last update (``--eval-every`` counts RvS epochs)."""
    from superb.agents.dt import DTPolicy, load_dt, save_dt, train_dt

    if (record := _finished(ctx, seed, column, load_dt)) is not None:
        return record
    folder = _seed_dir(ctx, seed)
    n = column.label_iteration
    stopwatch = _Stopwatch()
    checkpoint = _training_checkpoint(ctx, seed, column.key, ctx.config.dt, stopwatch)
    model = train_dt(
        ctx.data,
        superb.labels[n],
        ctx.config.dt,
        stage_seed(seed, 30, column.seed_index),
        progress=ctx.progress,
        log=_train_logger(ctx, seed, column.key),
        checkpoint=checkpoint,
    )
    evaluations: list[dict[str, Any]] = []
    if (evaluate := _evaluator(ctx, seed)) is not None:
        targets = _run_targets(ctx, column, superb, model)
        summary = evaluate(DTPolicy(model, ctx.plan.eval_episodes), targets)
        record = {"seed": seed, "column": column.key, "epoch": ctx.config.dt.steps, **summary}
        evaluations.append(record)
        ctx.metrics.add(record)
    save_dt(folder / f"policy-{column.key}.msgpack", model, {"column": column.key, "seed": seed})
    checkpoint.discard()
    record = _column_record(column, seed, evaluations, stopwatch.seconds())
    write_text(folder / f"{column.key}.json", jsonio.dumps(record, indent=1))
    ctx.metrics.flush()
    return record


def rvsr_labels_and_target(
    data: Trajectories, spec: DatasetSpec | None, targets: TargetConfig
) -> tuple[np.ndarray, TargetRule]:
    """RvS-R's labels and target (Emmons et al. 2021): the average reward-to-go of the stored
    rewards, and a constant target ``targets.rvsr_fraction`` of the way from the worst to the
    best average reward: D4RL's reference returns per step of the evaluation episode where the
    dataset has them (their "of expert"), else the labels' own range ("of demos")."""
    from superb.core.returns import average_reward_to_go

    labels = average_reward_to_go(data)
    if spec is not None and spec.ref_scores is not None and spec.env is not None:
        low, high = (ref / spec.env.max_episode_steps for ref in spec.ref_scores)
    else:
        low, high = float(labels.min()), float(labels.max())
    value = low + (high - low) * targets.rvsr_fraction
    return labels, TargetRule("constant", value=value)


def iql_rewards(ctx: Context) -> np.ndarray:
    """The IQL column's rewards: the labels' (after the dataset's reward transform), or for
    Gym locomotion data IQL's own scaling, x 1000 / (max - min trajectory return)."""
    from superb.core.returns import scale_by_return_range

    if ctx.spec is not None and ctx.spec.iql_rewards == "locomotion":
        return scale_by_return_range(ctx.setup.rewards, ctx.data.recorded_trajectory_starts)
    return ctx.setup.rewards


def cql_rewards(ctx: Context) -> np.ndarray:
    """The CQL column's rewards: for sparse goal tasks (labels' rewards in {-1, 0}, i.e.
    r - 1) the config's ``reward_scale r + reward_bias`` of the raw 0/1 rewards (CORL's
    AntMaze 10 r - 5, the point mazes' r - 1), else the labels' own: Gym rewards unscaled,
    as CORL's Gym CQL (``normalize_reward: false``), not IQL's scaling."""
    from superb.agents.cql import sparse_goal_rewards

    rewards, config = ctx.setup.rewards, ctx.config.cql
    if np.isin(rewards, (-1.0, 0.0)).all():
        return sparse_goal_rewards(rewards + 1.0, config.reward_scale, config.reward_bias)
    return rewards


def _value_agent(
    ctx: Context, kind: str
) -> tuple[ModuleType, IQLConfig | CQLConfig, np.ndarray, int]:
    """The module, config (discount resolved), rewards and stage number of IQL or CQL."""
    if kind == "iql":
        from superb.agents import iql

        return iql, iql.with_run_discount(ctx.config.iql, ctx.setup.gamma), iql_rewards(ctx), 40
    from superb.agents import cql

    return cql, cql.with_run_discount(ctx.config.cql, ctx.setup.gamma), cql_rewards(ctx), 41


def value_stage(ctx: Context, seed: int, kind: str = "iql") -> dict[str, Any]:
    """Train and evaluate a value-based column, IQL or CQL (``kind``); its record. Their
    discount ``None`` is the labels' (quick presets)."""
    from superb.envs.evaluate import NO_TARGETS

    agent, config, rewards, stage = _value_agent(ctx, kind)
    load, save = getattr(agent, f"load_{kind}"), getattr(agent, f"save_{kind}")
    column = Column(kind)
    if (record := _finished(ctx, seed, column, load)) is not None:
        return record
    folder = _seed_dir(ctx, seed)
    stopwatch = _Stopwatch()
    train_on = getattr(agent, f"train_{kind}_on")
    checkpoint = _training_checkpoint(ctx, seed, column.key, config, stopwatch)
    model = train_on(
        ctx.data,
        config,
        stage_seed(seed, stage),
        rewards=rewards,
        progress=ctx.progress,
        log=_train_logger(ctx, seed, column.key),
        checkpoint=checkpoint,
    )
    save(folder / f"policy-{kind}.msgpack", model, {"column": kind, "seed": seed})
    checkpoint.discard()
    evaluations = []
    evaluate = _evaluator(ctx, seed)
    if evaluate is not None:
        actions = value_actions(ctx.config.evaluation.actions, seed, column, agent, model)
        summary = evaluate(actions, NO_TARGETS)
        record = {"seed": seed, "column": kind, "epoch": config.steps, **summary}
        evaluations.append(record)
        ctx.metrics.add(record)
    result = _column_record(column, seed, evaluations, stopwatch.seconds())
    write_text(folder / f"{kind}.json", jsonio.dumps(result, indent=1))
    ctx.metrics.flush()
    return result
