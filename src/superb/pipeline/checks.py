"""A run's input checks: everything that can be refused before a stage runs or a file is
written, each as a one-line :class:`~superb.errors.SuperbError` naming the field to change.

:func:`check_inputs` is what :func:`superb.pipeline.run.prepare_inputs` calls once the dataset
is loaded; ``superb augment`` calls the two checks that apply to it. The target rules' own
look-ups (:func:`corl_target_return`, :func:`match_windows`) are here too, since a rule that
does not apply must fail here, up front, and not when the stage reaches it; the stages read
them again to build the evaluation's targets.
"""

from __future__ import annotations

import itertools
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from superb.core.augment import LabelSetup, label_setup
from superb.errors import DataError, SuperbError
from superb.pipeline.columns import Column
from superb.pipeline.config import SuperbConfig, TargetConfig
from superb.pipeline.plan import RunPlan

if TYPE_CHECKING:
    from superb.core.qrn import QRNConfig
    from superb.data.trajectories import Trajectories
    from superb.envs.registry import DatasetSpec
    from superb.pipeline.dt_match import EpisodeWindows

__all__ = [
    "check_data_size",
    "check_dataset_available",
    "check_dt_match",
    "check_dt_targets",
    "check_eval_episodes",
    "check_head",
    "check_inputs",
    "check_network_sizes",
    "check_time_limit",
    "corl_target_return",
    "match_windows",
    "matches_dt_targets",
    "resolve_labels",
]


def check_inputs(
    plan: RunPlan, config: SuperbConfig, data: Trajectories, spec: DatasetSpec | None
) -> LabelSetup:
    """Every check of a run's inputs, in the order their errors are reported; the run's
    label setup (:func:`resolve_labels`)."""
    setup = resolve_labels(config, spec, data)
    check_time_limit(config.qrn, spec, data)
    check_dt_targets(config.targets, plan.columns, plan.dataset, setup)
    check_dt_match(config.targets, plan.columns, data, config.dt.context)
    check_head(config, setup)
    return setup


def resolve_labels(
    config: SuperbConfig, spec: DatasetSpec | None, data: Trajectories
) -> LabelSetup:
    """The label setup: the config's choices, else the dataset's registry defaults.

    Refuses a dataset that has no rewards (a raw goal-conditioned file read with zeros in
    their place): labels of all-zero rewards would train silently on nothing.
    """
    if data.metadata.get("has_rewards") is False:
        raise DataError(
            "rewards",
            "the file has none (goal-conditioned data): use a single-task dataset "
            "(e.g. NAME-singletask-task1) or add rewards",
            _source(data),
        )
    labels = config.labels
    gamma = labels.gamma if labels.gamma is not None else (spec.gamma if spec else 0.99)
    transform = labels.reward_transform
    if transform == "auto":
        transform = spec.reward_transform if spec else "identity"
    return label_setup(
        data, gamma=gamma, reward_transform=transform, end_rule=labels.end_rule, floor=labels.floor
    )


def check_time_limit(
    qrn_config: QRNConfig, spec: DatasetSpec | None, data: Trajectories | None = None
) -> None:
    """A time-aware return model (``qrn.time_limit`` = H) reads the fraction (H - t) / H of
    an episode left; that is only the steps left when H is the step limit of the dataset's
    env. Another H would train on one clock and act on another, and a recorded trajectory
    longer than H has no clock at all past H: both refused up front (a user's own file has
    no env to check H against, so its trajectories are)."""
    limit = qrn_config.time_limit
    if limit is None:
        return
    if spec is not None and spec.env is not None and limit != spec.env.max_episode_steps:
        raise SuperbError(
            f"qrn.time_limit={limit}: {spec.name}'s episodes end at "
            f"{spec.env.max_episode_steps} steps (its env's step limit); "
            f"set qrn.time_limit={spec.env.max_episode_steps}"
        )
    if data is None or data.num_steps == 0:
        return
    starts = data.recorded_trajectory_starts
    lengths = np.diff(starts)
    longest = int(np.argmax(lengths))
    if lengths[longest] <= limit:
        return
    # the field that ends a trajectory at a step limit, in each format's own words
    field = {"d4rl": "timeouts", "minari": "truncations"}.get(
        str(data.metadata.get("format")), "terminals"
    )
    raise DataError(
        field,
        f"a trajectory runs {int(lengths[longest]):,} steps (rows {int(starts[longest]):,}-"
        f"{int(starts[longest + 1]) - 1:,}), longer than qrn.time_limit={limit}: set it to "
        "the env's step limit, or qrn.time_limit=null for a return model without the clock",
        _source(data),
    )


def _source(data: Trajectories) -> str:
    """The file (else the dataset name) a refusal of ``data`` names."""
    return str(data.metadata.get("source") or data.metadata.get("dataset") or "the dataset")


def check_head(config: SuperbConfig, setup: LabelSetup) -> None:
    """A bounded return-model head needs the range the run will clip to: refused up front."""
    from superb.core.augment import range_clipped
    from superb.core.qrn import head_mode

    if config.qrn.head == "free":
        return
    try:
        head_mode(range_clipped(config.qrn, setup, config.labels.clip_targets))
    except SuperbError as error:
        raise SuperbError(
            f"qrn.head={config.qrn.head}: {error}; this run has labels.clip_targets="
            f"{str(config.labels.clip_targets).lower()} and returns in "
            f"[{setup.floor:g}, {setup.ceiling:g}]"
        ) from None


# ---------------------------------------------------------------------------- sizes
# Bytes a run holds per transition of its dataset: a base (flags, rewards, the labels of every
# iteration, return-model predictions and the generator's own arrays) and a part per
# observation feature (observations, next observations, actions, minibatches). Measured on a
# point maze (2 features): a run's peak memory grows by about 290 bytes per transition.
BYTES_PER_TRANSITION = 256
BYTES_PER_FEATURE = 32
# Memory of one evaluation episode: the episodes are stepped in lockstep, each in an env of
# its own (measured: 1.1 MB for hopper, 2.0 MB for a point maze, 2.2 MB for the ant).
BYTES_PER_EPISODE = 3_000_000


def check_data_size(dataset: str, size: int | None, option: str = "--data-size") -> None:
    """Refuse a generated dataset too large for this machine's memory, before it is made:
    the estimate (transitions x bytes per transition) against the machine's memory."""
    from superb.common.resources import machine_memory
    from superb.data.files import human_bytes
    from superb.envs.registry import resolve

    try:
        spec = resolve(dataset)
    except SuperbError:
        return  # a file or a Minari id: read as it is, its size is the file's
    if spec.origin != "generated":
        return
    steps = spec.default_size if size is None else size
    features = spec.env.observation_dim if spec.env and spec.env.observation_dim else 2
    per_step = BYTES_PER_TRANSITION + BYTES_PER_FEATURE * features
    need, have = steps * per_step, machine_memory()
    if have is not None and need > have:
        raise SuperbError(
            f"{option} {steps:,}: {dataset} at this size needs about {human_bytes(need)} of "
            f"memory ({steps:,} transitions x ~{per_step} bytes), and this machine has "
            f"{human_bytes(have)}; choose a smaller {option}"
        )


def check_eval_episodes(episodes: int, option: str = "--episodes") -> None:
    """Refuse more evaluation episodes than this machine can hold at once (they run in
    lockstep, an env each): the estimate against the machine's memory."""
    from superb.common.resources import machine_memory
    from superb.data.files import human_bytes

    need, have = episodes * BYTES_PER_EPISODE, machine_memory()
    if have is not None and need > have:
        most = have // BYTES_PER_EPISODE
        raise SuperbError(
            f"{option} {episodes:,}: the episodes are evaluated at once, an env each, which "
            f"needs about {human_bytes(need)} of memory (~{human_bytes(BYTES_PER_EPISODE)} "
            f"per episode), and this machine has {human_bytes(have)}; at most about "
            f"{most:,} episodes fit"
        )


# The weights, their gradients and Adam's two moments, float32; and a margin of widths for
# the layers a config does not size (inputs, action outputs).
BYTES_PER_PARAMETER = 16
EDGE_WIDTH = 64


def _training_bytes(section: object) -> tuple[str, int]:
    """The field of a config section that sizes its largest network (``hidden``,
    ``*_hidden``, ``num_quantiles``, DT's ``embed_dim`` or ``context``) and the memory that
    network needs to train (weights with their optimizer state, times ``members`` for an
    ensemble; for DT also the attention of a minibatch); ("", 0) for a section without one."""
    from dataclasses import fields

    largest = ("", 0)
    outputs = max(EDGE_WIDTH, getattr(section, "num_quantiles", 0))
    for item in fields(section):  # type: ignore[arg-type]
        if item.name == "hidden" or item.name.endswith("_hidden"):
            hidden = getattr(section, item.name)
            widths = [EDGE_WIDTH, *hidden, outputs]
            count = sum(a * b for a, b in itertools.pairwise(widths))
            need = count * getattr(section, "members", 1) * BYTES_PER_PARAMETER
            named = "num_quantiles" if outputs > max(hidden, default=EDGE_WIDTH) else item.name
            largest = max(largest, (named, need), key=lambda pair: pair[1])
    if hasattr(section, "embed_dim") and hasattr(section, "context"):
        d = section  # a DTConfig
        weights = 12 * d.num_layers * d.embed_dim**2 * BYTES_PER_PARAMETER  # type: ignore
        tokens = 3 * d.context  # type: ignore[attr-defined]
        # the attention weights of every layer, kept for the gradient: float32, x 2 for it
        attention = 8 * d.batch_size * d.num_heads * d.num_layers * tokens**2  # type: ignore
        named = "context" if attention > weights else "embed_dim"
        largest = max(largest, (named, weights + attention), key=lambda pair: pair[1])
    return largest


def check_network_sizes(plan: RunPlan, config: SuperbConfig) -> None:
    """Refuse a network too large for this machine's memory (``--set qrn.hidden=[100000000]``
    would allocate until the machine gives out, ``dt.context=100000`` fail in the DT's first
    update): its estimate against the machine's memory, for the sections the run's columns
    use."""
    from superb.common.resources import machine_memory
    from superb.data.files import human_bytes

    have = machine_memory()
    if have is None:
        return
    columns = plan.columns
    kinds = {c.kind for c in columns}
    used = {
        "qrn": any(c.needs_superb for c in columns),
        "policy": bool(kinds & {"bc", "pbc", "rvs", "rvsr", "sb", "auto"}),
        "iql": "iql" in kinds,
        "cql": "cql" in kinds,
        "dt": bool(kinds & {"dt", "dtsb"}),
    }
    for name in (n for n, is_used in used.items() if is_used):
        field, need = _training_bytes(getattr(config, name))
        if need > have:
            value = getattr(getattr(config, name), field)
            shown = list(value) if isinstance(value, tuple) else value
            raise SuperbError(
                f"{name}.{field}={shown}: a network of this size needs about "
                f"{human_bytes(need)} of memory to train (its weights with their optimizer "
                f"state{', and its attention' if name == 'dt' else ''}), and this machine "
                f"has {human_bytes(have)}"
            )


def check_dataset_available(dataset: str, size: int | None = None, seed: int = 0) -> None:
    """Refuse a dataset that cannot be read or made here, without loading or generating
    anything: a missing file, an unknown name, a D4RL or OGBench file not downloaded (with
    the error loading it gives), or a generated one not cached yet whose cache folder
    (``$SUPERB_DATA``, default ``~/.cache/superb``) cannot be written."""
    from superb.common.paths import check_folder
    from superb.envs import datasets
    from superb.envs.registry import cache_dir, looks_like_path, resolve

    path = Path(dataset).expanduser()
    if path.exists() or looks_like_path(dataset):
        if not path.exists():
            raise DataError("file", "no such file or folder", dataset)
        return
    spec = resolve(dataset)
    if datasets.is_available(spec, size, seed):
        return
    if spec.origin == "generated":
        home = os.environ.get("HOME")
        if os.environ.get("SUPERB_DATA") == "":
            raise SuperbError(
                "SUPERB_DATA is set but empty: name the dataset cache's folder, or unset it "
                "(default ~/.cache/superb)"
            )
        if "SUPERB_DATA" in os.environ:
            check_folder(cache_dir(), "SUPERB_DATA=")
        elif home and os.path.lexists(home) and not os.path.isdir(home):
            raise SuperbError(
                f"HOME={home}: not a folder, so the dataset cache ~/.cache/superb cannot be "
                "made (set SUPERB_DATA to a folder for it)"
            )
        else:
            check_folder(cache_dir(), "the dataset cache")
        return
    datasets.load(dataset)  # not there: its own error, found before anything is read
    raise DataError("file", "not found", dataset)


# ---------------------------------------------------------------------------- DT targets
def corl_target_return(dataset: str) -> float:
    """CORL's DT target return for ``dataset`` (a name or a D4RL-named file, e.g.
    ``hopper-medium-replay`` or ``.../hopper-medium-replay-v2.hdf5``), from its env."""
    from superb.agents.dt import CORL_TARGET_RETURNS

    env = Path(dataset).name.lower().split("-")[0]
    if env not in CORL_TARGET_RETURNS:
        raise SuperbError(
            f"targets.dt_rule=corl: CORL's DT target returns are for "
            f"{', '.join(sorted(CORL_TARGET_RETURNS))}; {dataset} is none of them "
            "(use targets.dt_rule=column)"
        )
    return CORL_TARGET_RETURNS[env]


def check_dt_targets(
    cfg: TargetConfig, columns: list[Column], dataset: str, setup: LabelSetup
) -> None:
    """``targets.dt_rule=corl`` is CORL's undiscounted return of a Gym env: refused up front
    for a run with a ``dt`` column on another dataset or on discounted or transformed labels,
    where the number would mean another return."""
    if cfg.dt_rule != "corl" or not any(c.kind == "dt" for c in columns):
        return
    corl_target_return(dataset)
    if setup.gamma != 1.0 or setup.reward_transform != "identity":
        raise SuperbError(
            f"targets.dt_rule=corl: CORL's targets are undiscounted returns of the stored "
            f"rewards, and this run's labels have gamma {setup.gamma:g} and reward transform "
            f"{setup.reward_transform} (set labels.gamma=1 and labels.reward_transform="
            "identity, or targets.dt_rule=column)"
        )


def matches_dt_targets(cfg: TargetConfig, column: Column) -> bool:
    """Whether ``column`` starts from the target its trained DT reads as the best episodes'
    (``targets.dt_rule=match`` for ``dt``, ``targets.dtsb_rule=match`` for ``dt-sbN``)."""
    return (column.kind == "dt" and cfg.dt_rule == "match") or (
        column.kind == "dtsb" and cfg.dtsb_rule == "match"
    )


def match_windows(column: Column, data: Trajectories, context: int) -> EpisodeWindows:
    """The best episodes' openings the match rule reads (:mod:`superb.pipeline.dt_match`); a
    one-line error naming the rule when no episode is ``context`` steps long."""
    from superb.pipeline import dt_match

    field = "dt_rule" if column.kind == "dt" else "dtsb_rule"
    try:
        return dt_match.best_episode_windows(
            data.observations,
            data.actions,
            data.rewards,
            data.episode_starts,
            dt_match.MATCH_EPISODES,
            context,
        )
    except SuperbError as error:
        raise SuperbError(f"targets.{field}=match ({column.key}): {error}") from None


def check_dt_match(
    cfg: TargetConfig, columns: list[Column], data: Trajectories, context: int
) -> None:
    """The match rule needs an episode as long as the DT's context (``dt.context``, which
    the trained model keeps): refused up front, before the DT trains."""
    for column in columns:
        if matches_dt_targets(cfg, column):
            match_windows(column, data, context)
