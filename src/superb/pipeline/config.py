"""Frozen configs for every stage, the named presets, overrides and JSON round trips.

A :class:`SuperbConfig` nests one dataclass per stage: ``labels`` (returns and relabelling),
``qrn`` (:class:`superb.core.qrn.QRNConfig`), ``augment`` (the SUPERB loop), ``policy``
(:class:`superb.agents.rvs.PolicyConfig`), ``targets`` (evaluation targets) and ``iql``
(:class:`superb.agents.iql.IQLConfig`, the value-based baseline column), ``dt``
(:class:`superb.agents.dt.DTConfig`, the Decision Transformer columns) and ``cql``
(:class:`superb.agents.cql.CQLConfig`). Presets:

``paper-antmaze``
    Appendix B with the AntMaze values: r - 1 rewards, gamma 0.997, the paper's end-of-episode
    rule, QRN 5 x (3 x 512) trained 5 epochs at lr 1e-3 with targets clipped to
    [-1/(1-gamma), 0], ensemble mean, top 5 of 20 quantiles, policy 2 x 1024 for 100 epochs.
``paper-gym``
    The Gym values: raw rewards, undiscounted (gamma 1, as RvS), QRN lr 3e-4 for 10 epochs,
    ensemble min, policy 400 epochs; DT from CORL's target returns, RvS-R at reward fraction
    0.4 (``_GYM_TARGETS``).
``quick``
    Sized for a 2-core CPU (docs/design-notes.md): QRN 3 x (3 x 256) for 4 epochs, policy
    2 x 256 for 10 epochs, the ``bootstrap`` end-of-episode rule, the dataset's own reward
    transform and discount (0.997 for the point mazes); proposals average the top 2 of 20
    quantiles, targets are the top quantile + 20 clipped to the feasible returns, and every
    policy samples its actions (all measured in experiments/README.md). The IQL column runs
    200k updates at the labels' discount (:func:`superb.agents.iql.iql_preset`), the CQL
    column CORL's maze2d settings at CPU size (``quick-pointmaze``).
``quick-gym``
    ``paper-gym``'s semantics (raw rewards, gamma 1, the paper's end rule, ensemble min, top 5)
    at ``quick``'s network sizes, policies trained 200 epochs, mean actions and IQL's
    locomotion settings at 200k updates: for Gym datasets on a CPU (generated medium and
    expert sets at 200k transitions). Its return model reads the fraction of the 1000-step
    limit left and its targets ask 300 above V(G|s) (``QUICK_GYM_DELTA``).
``quick-antmaze``
    ``paper-antmaze``'s return model, proposals and 2 x 1024 policy for AntMaze on a CPU: the
    policy trained 25 epochs instead of 100, the ``bootstrap`` end-of-episode rule, targets
    delta 60 above V(G|s) and sampled actions (chosen on antmaze-medium-diverse, data seed 0,
    training seed 0; experiments/README.md, ``antmaze-cpu.toml``); IQL, CQL and DT at
    ``quick-antmaze-small``'s sizes. About 70 min a seed on one core.
``quick-antmaze-small``
    ``quick`` for AntMaze at a fraction of that cost: proposals from the top 5 quantiles (the
    paper's) and a 2 x 512 policy, chosen on ``antmaze-medium-stitch-singletask`` and one
    column of ``antmaze-medium-diverse`` (experiments/README.md); the datasets' own r - 1
    rewards and gamma 0.997; CORL's AntMaze CQL at CPU size (cql preset ``quick``). It
    solves the umaze but rarely the medium and large mazes (docs/results.md).

Every field can be overridden with ``section.field=value`` strings (:func:`apply_overrides`).
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from dataclasses import dataclass, field, replace
from typing import Any

from superb.agents.cql import CQLConfig, cql_preset
from superb.agents.dt import DTConfig, dt_preset
from superb.agents.iql import IQLConfig, iql_preset
from superb.agents.rvs import PolicyConfig
from superb.core.augment import END_RULES
from superb.core.qrn import AGGREGATES, QRNConfig
from superb.core.returns import REWARD_TRANSFORMS
from superb.core.stopping import StoppingRule
from superb.errors import SuperbError

__all__ = [
    "PRESETS",
    "AugmentConfig",
    "EvaluationConfig",
    "LabelConfig",
    "SuperbConfig",
    "TargetConfig",
    "apply_overrides",
    "check_consistent",
    "config_from_dict",
    "config_to_dict",
    "get_preset",
]

TARGET_RULES: tuple[str, ...] = ("dynamic", "static")
DT_TARGET_RULES: tuple[str, ...] = ("column", "corl", "match")
DTSB_TARGET_RULES: tuple[str, ...] = ("column", "match")
ACTION_CHOICES: tuple[str, ...] = ("mean", "sample")


def _choice(section: str, name: str, value: object, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise SuperbError(f"{section}.{name} must be one of {choices}, got {value!r}")


@dataclass(frozen=True)
class LabelConfig:
    """How return labels are computed from rewards."""

    # None / "auto": the dataset's own defaults (its registry entry; 0.99 and identity for an
    # unknown file). The paper presets name them.
    gamma: float | None = None
    reward_transform: str = "auto"
    end_rule: str = "bootstrap"
    # The least return any state can have; None: min(0, least reward) / (1 - gamma). It is the
    # value after a timeout for Monte-Carlo labels and the floor of the bootstrap rule.
    floor: float | None = None
    # Clip the return model's targets to the feasible range [floor, ceiling] (Appendix B.1).
    clip_targets: bool = True

    def __post_init__(self) -> None:
        if self.gamma is not None and not 0.0 < self.gamma <= 1.0:
            raise SuperbError(f"labels.gamma must be in (0, 1], got {self.gamma}")
        _choice("labels", "reward_transform", self.reward_transform, ("auto", *REWARD_TRANSFORMS))
        _choice("labels", "end_rule", self.end_rule, END_RULES)


@dataclass(frozen=True)
class AugmentConfig:
    """The SUPERB loop (Algorithm 1). How many iterations is the run's choice
    (``--iterations``), not the config's."""

    aggregate: str = "mean"  # across ensemble members: mean (AntMaze) or min (Gym)
    top_k: int = 5  # proposals average the top k quantiles
    # Table 2's ablation for every SB(n) column: the policy trains on the Monte-Carlo labels
    # too (every step twice); the method superb-keep-original adds it as a column of its own
    keep_original: bool = False
    # --iterations auto (superb.core.stopping): stop at the first N whose reach (the fraction of
    # steps raised above their Monte-Carlo label by auto_margin of its range) is auto_target,
    # or when an iteration raises fewer than auto_min_gain more steps
    auto_target: float = 0.55
    auto_margin: float = 0.05
    auto_min_gain: float = 0.01

    def stopping_rule(self, max_iterations: int) -> StoppingRule:
        return StoppingRule(
            max_iterations=max_iterations,
            margin=self.auto_margin,
            target=self.auto_target,
            min_gain=self.auto_min_gain,
        )

    def __post_init__(self) -> None:
        try:
            self.stopping_rule(1)
        except SuperbError as error:
            raise SuperbError(f"augment.auto_*: {error}") from None
        if not isinstance(self.keep_original, bool):
            raise SuperbError(
                f"augment.keep_original must be true or false, got {self.keep_original!r}"
            )
        _choice("augment", "aggregate", self.aggregate, AGGREGATES)
        if not isinstance(self.top_k, int) or self.top_k < 1:
            raise SuperbError(f"augment.top_k must be an int >= 1, got {self.top_k!r}")


@dataclass(frozen=True)
class TargetConfig:
    """Target returns at evaluation (Section 3.5)."""

    rule: str = "dynamic"  # dynamic: top quantiles of V(G|s) + delta each step; static: fixed
    delta: float = 0.0
    top_k: int = 5
    aggregate: str = "mean"
    static_value: float | None = None  # static rule's start target; None: the largest label
    clip: bool = False  # clip targets to the feasible returns [floor, ceiling] every step
    # never ask for more than the largest label the column's policy was trained on (a target
    # above every label asks the policy to extrapolate; with delta > 0 on data whose best
    # episodes are the best returns reachable, as an expert's, it does)
    label_cap: bool = False
    # RvS-R's constant target: this fraction of the way from the worst to the best average
    # reward-to-go (D4RL's reference returns per step where the dataset has them, else the
    # data's own range), as Emmons et al.'s "reward fraction"
    rvsr_fraction: float = 1.0
    # The dt column's targets: "column", the rule above on the Monte-Carlo return model (as
    # RvS); "corl", CORL's fixed target return of the Gym env (superb.agents.dt
    # CORL_TARGET_RETURNS) decremented by each reward; "match", the static rule from the
    # start target at which the trained DT best repeats the openings of the data's best
    # episodes (superb.pipeline.dt_match); it ignores rule, delta and static_value and keeps
    # the labels' discount, reward transform and clip.
    dt_rule: str = "column"
    # DT-SB(n)'s targets: "column", SB(n)'s (the rule above on its return model); "match".
    dtsb_rule: str = "column"

    def __post_init__(self) -> None:
        _choice("targets", "rule", self.rule, TARGET_RULES)
        _choice("targets", "dt_rule", self.dt_rule, DT_TARGET_RULES)
        _choice("targets", "dtsb_rule", self.dtsb_rule, DTSB_TARGET_RULES)
        if not (isinstance(self.rvsr_fraction, int | float) and math.isfinite(self.rvsr_fraction)):
            raise SuperbError(
                f"targets.rvsr_fraction must be a finite number, got {self.rvsr_fraction!r}"
            )
        _choice("targets", "aggregate", self.aggregate, AGGREGATES)
        if not isinstance(self.top_k, int) or self.top_k < 1:
            raise SuperbError(f"targets.top_k must be an int >= 1, got {self.top_k!r}")


@dataclass(frozen=True)
class EvaluationConfig:
    """How every column's policy acts in the simulator.

    ``actions="mean"`` takes the Gaussian's mean (the RvS code's practice, deterministic);
    ``"sample"`` draws each action from the trained Gaussian p(a | s, g), the policy the paper
    defines (Section 2), from a generator seeded per evaluation, so runs still reproduce.
    With near-deterministic dynamics a mean-action policy that meets a spot where the data's
    actions average to almost nothing stays there for the rest of the episode; sampling moves
    it on (experiments/README.md measures both).
    """

    actions: str = "mean"

    def __post_init__(self) -> None:
        _choice("evaluation", "actions", self.actions, ACTION_CHOICES)


@dataclass(frozen=True)
class SuperbConfig:
    labels: LabelConfig = field(default_factory=LabelConfig)
    qrn: QRNConfig = field(default_factory=QRNConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    targets: TargetConfig = field(default_factory=TargetConfig)
    iql: IQLConfig = field(default_factory=lambda: iql_preset("quick"))  # the IQL column
    dt: DTConfig = field(default_factory=lambda: _maze_dt("quick"))  # the DT columns
    cql: CQLConfig = field(default_factory=lambda: cql_preset("quick"))  # the CQL column
    evaluation: EvaluationConfig = field(default_factory=EvaluationConfig)


def check_consistent(config: SuperbConfig) -> SuperbConfig:
    """``config`` when its sections agree with each other; a one-line error otherwise.

    Checked once a config is complete (after all overrides), not per field, so that overrides
    can change two fields that only make sense together in either order.
    """
    if config.evaluation.actions == "sample" and config.policy.loss == "mse":
        raise SuperbError(
            "evaluation.actions=sample needs a distribution to sample, but policy.loss=mse "
            "trains none: set evaluation.actions=mean"
        )
    return config


# The maze presets' labels are r - 1 discounted at 0.997, in [-333, 0]: DT multiplies its
# return tokens by 3e-3 to bring them to [-1, 0] (CORL's AntMaze DT reads raw 0/1 rewards at
# scale 1, the same range).
MAZE_DT_REWARD_SCALE = 3e-3


def _maze_dt(name: str) -> DTConfig:
    return replace(dt_preset(name), reward_scale=MAZE_DT_REWARD_SCALE)


def _paper_antmaze() -> SuperbConfig:
    return SuperbConfig(
        labels=LabelConfig(gamma=0.997, reward_transform="antmaze", end_rule="paper"),
        qrn=QRNConfig(),
        augment=AugmentConfig(aggregate="mean", top_k=5),
        policy=PolicyConfig(hidden=(1024, 1024), epochs=100),
        targets=TargetConfig(rule="dynamic", aggregate="mean", top_k=5),
        iql=iql_preset("paper"),
        dt=_maze_dt("paper-antmaze"),
        cql=cql_preset("paper"),
    )


# The Gym presets' targets: ensemble min over the top 5 quantiles for RvS and SB(n) (the
# paper's). DT from CORL's fixed target returns, as CORL and the paper's DT numbers. RvS-R at
# 0.4 of the way from D4RL's random to expert reward per step: chosen on
# halfcheetah-medium-replay (data seed 0, training seed 0) from Emmons et al.'s sweep 0.3-1.2,
# where 1.0 asked for 12.1 per step against the buffer's best 5.0 and scored 0.1, 0.4 40.2
# (experiments/README.md); the other datasets and seeds are reported on it untuned.
_GYM_TARGETS = TargetConfig(
    rule="dynamic", aggregate="min", top_k=5, dt_rule="corl", rvsr_fraction=0.4
)


def _paper_gym() -> SuperbConfig:
    return SuperbConfig(
        labels=LabelConfig(
            gamma=1.0, reward_transform="identity", end_rule="paper", clip_targets=False
        ),
        qrn=QRNConfig(learning_rate=3e-4, epochs=10),
        augment=AugmentConfig(aggregate="min", top_k=5),
        policy=PolicyConfig(hidden=(1024, 1024), epochs=400),
        targets=_GYM_TARGETS,
        iql=iql_preset("paper-locomotion"),
        dt=dt_preset("paper-locomotion"),
        cql=cql_preset("paper-locomotion"),
    )


def _quick() -> SuperbConfig:
    return SuperbConfig(
        labels=LabelConfig(end_rule="bootstrap"),
        qrn=QRNConfig(members=3, hidden=(256, 256, 256), epochs=4),
        # Chosen by the demo screen (experiments/README.md): proposals from the top 2 of 20
        # quantiles propagate labels about one episode per iteration without saturating them;
        # targets from the top quantile + 20 ask for the returns the labels actually reach.
        augment=AugmentConfig(aggregate="mean", top_k=2),
        policy=PolicyConfig(hidden=(256, 256), epochs=10),
        # Clipped to the feasible returns: near the goal the return model's top quantile
        # overshoots the best possible return 0 (+16 on the medium maze, +85 on the large), and
        # a policy asked for an impossible return walks into the corner past the goal.
        targets=TargetConfig(rule="dynamic", aggregate="mean", top_k=1, delta=20.0, clip=True),
        # Sampled actions: SB(2) reaches the goal in 8 of 9 (data, training) seed pairs on the
        # medium stitch maze against 5 of 9 with mean actions (experiments/README.md).
        evaluation=EvaluationConfig(actions="sample"),
        # CORL's maze2d CQL, its setting for 2-D point mazes: the AntMaze one's Lagrange gap
        # cannot be met with 2-D actions (cql_preset, docs/baselines.md)
        cql=cql_preset("quick-pointmaze"),
    )


# quick-gym's two choices where the paper is silent or tunes per environment, made at 50
# evaluation episodes over training seeds 0-2 (experiments/README.md, gym-defaults.toml):
# a return model that reads the fraction of Gym's 1000-step limit left (with gamma 1 a
# state-only model has no clock, and on halfcheetah-medium-replay its labels run to three
# times the best episode's return and every SB column to 2-4 points against RvS's 22-36;
# with the clock all sit at RvS's 35-36), and targets 300 above V(G|s) (the paper tunes
# delta per environment; on hopper-medium-replay with the clock delta 300 lifted the mean of
# every column, RvS 40.6 -> 45.5 and SB(1-3) 53.0 / 41.6 / 27.4 -> 75.7 / 50.1 / 36.5, while
# delta 1000 and the lower top-10 / top-20 quantile targets lowered most). Chosen on
# halfcheetah- and hopper-medium-replay and hopper-medium; the walker2d and
# halfcheetah-medium sets are reported on them untuned.
QUICK_GYM_TIME_LIMIT = 1000
QUICK_GYM_DELTA = 300.0


def _quick_gym() -> SuperbConfig:
    """``paper-gym``'s semantics at ``quick``'s sizes: raw rewards, undiscounted,
    the paper's end-of-episode rule (a 1000-step timeout ends the return, as RvS's
    return-to-go), no clipping (gamma 1 has no finite feasible range), ensemble min for
    proposals and targets (the paper's Gym choice: pessimism where the data is dense and the
    danger is overestimation), mean actions at evaluation (the RvS code's practice on Gym),
    IQL's locomotion settings at 200k updates (discount 0.99, rewards scaled by the
    trajectory-return range as IQL's code) and CQL's at quick's sizes. Two choices of its
    own, for Gym's 1000-step episodes: a time-aware return model and targets delta 300
    above V(G|s) (``QUICK_GYM_DELTA``); ``paper-gym`` keeps the paper's literal setting."""
    quick = _quick()
    return replace(
        quick,
        labels=LabelConfig(
            gamma=1.0, reward_transform="identity", end_rule="paper", clip_targets=False
        ),
        qrn=replace(quick.qrn, time_limit=QUICK_GYM_TIME_LIMIT),
        augment=AugmentConfig(aggregate="min", top_k=5),
        targets=replace(_GYM_TARGETS, delta=QUICK_GYM_DELTA),
        iql=replace(iql_preset("paper-locomotion"), steps=200_000, chunk_steps=5000),
        # 200 epochs: on halfcheetah-medium-replay (110k, the tuning task, seed 0) RvS scored
        # 2.2 / 21.9 / 36.5 after 10 / 50 / 200 epochs (quick's 10 are ~1k updates)
        policy=replace(quick.policy, epochs=200),
        dt=replace(dt_preset("quick"), reward_scale=1e-3),
        cql=cql_preset("quick-locomotion"),  # CORL's Gym CQL at quick's sizes
        evaluation=EvaluationConfig(actions="mean"),
    )


def _quick_antmaze_small() -> SuperbConfig:
    """``quick`` with two changes measured on the ant (experiments/README.md, data seed 0,
    training seed 0): proposals from the top 5 of 20 quantiles (the paper's; top 2 pushes 12 %
    of the stitch labels above the maze's true values after 2 iterations and 33 % after 3,
    top 5 4 % after 3, and gives the first successes) and a 2 x 512 policy (SB(3) on
    antmaze-medium-diverse ends 4.6 from the goal against 9.6 at 2 x 256: the narrower
    policy walks the right corridors at a quarter of the ant's speed). 30 policy epochs
    instead of 10 changed nothing on the stitch task."""
    quick = _quick()
    return replace(
        quick,
        augment=replace(quick.augment, top_k=5),
        policy=replace(quick.policy, hidden=(512, 512)),
        cql=cql_preset("quick"),  # CORL's AntMaze CQL at quick's sizes
    )


# The CPU preset's policy budget and targets, chosen on antmaze-medium-diverse (data seed 0,
# training seed 0) from the paper-size run: its 2 x 1024 policy after 100 epochs, re-scored with
# `superb evaluate`, reached the goal in 0 % at delta 0 and 83 % at delta 60 with sampled
# actions (mean actions 67 %), against IQL's 73 % on the same data; seeds 1-2 reached 66 % and
# 84 % after 25 of their 100 epochs (experiments/README.md, antmaze-paper.toml's `tuned`).
QUICK_ANTMAZE_EPOCHS = 25
QUICK_ANTMAZE_DELTA = 60.0


def _quick_antmaze() -> SuperbConfig:
    """``paper-antmaze``'s SB(n) pipeline at a quarter of its policy budget, with the three
    choices the paper leaves open made on the ant: the ``bootstrap`` end-of-episode rule (the
    paper's rule labels a 1000-step timeout r alone, so the labels at a recording's end never
    learn that the goal is near; its policy reached the goal in 0 % at every delta tried), a
    delta of 60 above V(G|s) (the paper tunes delta per environment and N and does not give
    it) and sampled actions. Return model, proposals and policy width are the paper's: the
    small return model of ``quick-antmaze-small`` leaves the labels short of the start, and
    its policies rarely reach the goal. The baseline columns keep the small preset's sizes."""
    paper, small = _paper_antmaze(), _quick_antmaze_small()
    return replace(
        small,
        labels=replace(paper.labels, end_rule="bootstrap"),
        qrn=paper.qrn,
        augment=paper.augment,
        policy=replace(paper.policy, epochs=QUICK_ANTMAZE_EPOCHS),
        targets=replace(paper.targets, delta=QUICK_ANTMAZE_DELTA),
    )


PRESETS: dict[str, typing.Callable[[], SuperbConfig]] = {
    "paper-antmaze": _paper_antmaze,
    "paper-gym": _paper_gym,
    "quick": _quick,
    "quick-antmaze": _quick_antmaze,
    "quick-antmaze-small": _quick_antmaze_small,
    "quick-gym": _quick_gym,
}


def get_preset(name: str) -> SuperbConfig:
    if name not in PRESETS:
        raise SuperbError(f"unknown preset '{name}' (choose from {', '.join(PRESETS)})")
    return PRESETS[name]()


# ------------------------------------------------------------------ dict and JSON round trips
def config_to_dict(config: Any) -> Any:
    """A JSON-able dict of a (nested) config; tuples become lists."""
    if dataclasses.is_dataclass(config):
        return {f.name: config_to_dict(getattr(config, f.name)) for f in dataclasses.fields(config)}
    if isinstance(config, tuple):
        return [config_to_dict(v) for v in config]
    return config


def _field_types(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _coerce(value: Any, annotation: Any, where: str) -> Any:
    """Check and convert a JSON value to a field's annotated type."""
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(annotation)
        if value is None and type(None) in options:
            return None
        real = [option for option in options if option is not type(None)]
        if len(real) == 1:  # X | None: X's own message
            return _coerce(value, real[0], where)
        for option in options:
            if option is type(None):
                continue
            try:
                return _coerce(value, option, where)
            except SuperbError:
                continue
        raise SuperbError(f"{where}: {value!r} is not a valid {annotation}")
    if dataclasses.is_dataclass(annotation):
        if not isinstance(value, dict):
            raise SuperbError(f"{where}: expected a table of fields, got {value!r}")
        return _from_dict(annotation, value, where)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise SuperbError(f"{where}: expected a list, got {value!r}")
        (item,) = typing.get_args(annotation)[:1]
        return tuple(_coerce(v, item, where) for v in value)
    if annotation is bool:
        if not isinstance(value, bool):
            raise SuperbError(f"{where}: expected true or false, got {value!r}")
        return value
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise SuperbError(f"{where}: expected an integer, got {value!r}")
        return value
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SuperbError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(value):
            raise SuperbError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if annotation is str:
        if not isinstance(value, str):
            raise SuperbError(f"{where}: expected a string, got {value!r}")
        return value
    return value


def _from_dict(cls: type, values: dict[str, Any], where: str = "") -> Any:
    hints = _field_types(cls)
    unknown = sorted(set(values) - set(hints))
    if unknown:
        prefix = f"{where}." if where else ""
        raise SuperbError(f"unknown config field '{prefix}{unknown[0]}'")
    kwargs = {
        name: _coerce(value, hints[name], f"{where}.{name}" if where else name)
        for name, value in values.items()
    }
    return cls(**kwargs)


def config_from_dict(values: dict[str, Any]) -> SuperbConfig:
    """Rebuild a :class:`SuperbConfig` from :func:`config_to_dict` output (missing: defaults)."""
    return _from_dict(SuperbConfig, values)


def _parse_value(text: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text  # a bare string such as mean or bootstrap


def apply_overrides(config: SuperbConfig, overrides: list[str]) -> SuperbConfig:
    """Apply ``section.field=value`` overrides (values in JSON syntax; bare words are strings).

    Example: ``["qrn.epochs=3", "qrn.hidden=[64, 64]", "labels.end_rule=paper"]``.
    """
    for override in overrides:
        path, sep, raw = override.partition("=")
        if not sep or not path.strip():
            raise SuperbError(f"override '{override}' is not of the form section.field=value")
        names = path.strip().split(".")
        config = _replace_path(config, names, _parse_value(raw.strip()), path.strip())
    return check_consistent(config)


def _replace_path(obj: Any, names: list[str], value: Any, full: str) -> Any:
    hints = _field_types(type(obj))
    head = names[0]
    if head not in hints:
        raise SuperbError(f"unknown config field '{full}'")
    if len(names) == 1:
        return replace(obj, **{head: _coerce(value, hints[head], full)})
    child = getattr(obj, head)
    if not dataclasses.is_dataclass(child):
        raise SuperbError(f"unknown config field '{full}'")
    return replace(obj, **{head: _replace_path(child, names[1:], value, full)})
