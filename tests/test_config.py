"""Presets, overrides and JSON round trips of the stage configs."""

from __future__ import annotations

import dataclasses
import json
import tomllib
from pathlib import Path

import pytest

from superb.errors import SuperbError
from superb.pipeline.config import (
    PRESETS,
    SuperbConfig,
    apply_overrides,
    config_from_dict,
    config_to_dict,
    get_preset,
)


def test_paper_antmaze_values() -> None:
    config = get_preset("paper-antmaze")
    # Appendix B.1 / B.2 and Section 3.5, read off the paper.
    assert (config.qrn.members, config.qrn.hidden, config.qrn.num_quantiles) == (
        5,
        (512, 512, 512),
        20,
    )
    assert (config.qrn.kappa, config.qrn.batch_size, config.qrn.learning_rate) == (1.0, 1024, 1e-3)
    assert config.qrn.epochs == 5
    assert (config.augment.aggregate, config.augment.top_k) == ("mean", 5)
    assert (config.labels.gamma, config.labels.reward_transform) == (0.997, "antmaze")
    assert config.labels.end_rule == "paper" and config.labels.clip_targets
    assert (config.policy.hidden, config.policy.epochs) == ((1024, 1024), 100)
    gym = get_preset("paper-gym")
    assert (gym.qrn.learning_rate, gym.qrn.epochs, gym.augment.aggregate) == (3e-4, 10, "min")
    assert gym.policy.epochs == 400 and gym.labels.reward_transform == "identity"


def test_quick_uses_bootstrap_rule_and_dataset_defaults() -> None:
    labels = get_preset("quick").labels
    assert labels.end_rule == "bootstrap"
    assert labels.gamma is None and labels.reward_transform == "auto"


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_json_round_trip(name: str) -> None:
    config = get_preset(name)
    text = json.dumps(config_to_dict(config))
    assert config_from_dict(json.loads(text)) == config


def test_overrides() -> None:
    config = apply_overrides(
        get_preset("quick"),
        [
            "qrn.epochs=3",
            "qrn.hidden=[64, 64]",
            "labels.end_rule=paper",
            "policy.filter_top_fraction=0.1",
            "labels.floor=null",
            "targets.delta=2",
        ],
    )
    assert config.qrn.epochs == 3 and config.qrn.hidden == (64, 64)
    assert config.labels.end_rule == "paper"
    assert config.policy.filter_top_fraction == 0.1 and config.labels.floor is None
    assert config.targets.delta == 2.0 and isinstance(config.targets.delta, float)
    assert get_preset("quick").qrn.epochs == 4  # presets are not mutated


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("qrn.epochz=3", "unknown config field 'qrn.epochz'"),
        # fields that did nothing are no longer accepted
        ("augment.iterations=2", "unknown config field 'augment.iterations'"),
        ("seed=7", "unknown config field 'seed'"),
        # JSON's Infinity and NaN are numbers to json.loads, not to a config
        ("targets.delta=Infinity", "targets.delta: expected a finite number, got inf"),
        ("labels.floor=NaN", "labels.floor: expected a finite number, got nan"),
        ("augment.keep_original=1", "augment.keep_original: expected true or false"),
        ("qrn.epochs=three", "qrn.epochs: expected an integer, got 'three'"),
        ("qrn.epochs=1.5", "qrn.epochs: expected an integer"),
        ("labels.end_rule=sometimes", "labels.end_rule must be one of"),
        ("labels.gamma=1.5", "labels.gamma must be in (0, 1]"),
        ("augment.aggregate=max", "augment.aggregate must be one of"),
        ("targets.dtsb_rule=corl", "targets.dtsb_rule must be one of"),
        ("policy.conditioned=1", "policy.conditioned: expected true or false"),
        ("qrn", "is not of the form section.field=value"),
        ("seed.x=1", "unknown config field 'seed.x'"),
    ],
)
def test_bad_overrides(override: str, message: str) -> None:
    with pytest.raises(SuperbError) as info:
        apply_overrides(SuperbConfig(), [override])
    assert message in str(info.value)


def test_unknown_preset_and_field() -> None:
    with pytest.raises(SuperbError, match="unknown preset 'fast'"):
        get_preset("fast")
    with pytest.raises(SuperbError, match=r"unknown config field 'qrn\.width'"):
        config_from_dict({"qrn": {"width": 3}})


def test_evaluation_actions_per_preset_and_the_mse_combination() -> None:
    assert get_preset("quick").evaluation.actions == "sample"
    # the RvS code evaluates the Gaussian's mean; the paper presets keep it
    assert get_preset("paper-antmaze").evaluation.actions == "mean"
    assert get_preset("paper-gym").evaluation.actions == "mean"
    # an MSE policy has nothing to sample: one clear error once all overrides are in, in
    # either order of the two fields
    with pytest.raises(SuperbError, match=r"evaluation\.actions=mean"):
        apply_overrides(get_preset("quick"), ["policy.loss=mse"])
    for order in (
        ["policy.loss=mse", "evaluation.actions=mean"],
        ["evaluation.actions=mean", "policy.loss=mse"],
    ):
        config = apply_overrides(get_preset("quick"), order)
        assert (config.policy.loss, config.evaluation.actions) == ("mse", "mean")
    with pytest.raises(SuperbError, match=r"evaluation\.actions must be one of"):
        apply_overrides(get_preset("quick"), ["evaluation.actions=mode"])


def test_quick_clips_targets_and_the_paper_presets_do_not() -> None:
    assert get_preset("quick").targets.clip
    assert not get_preset("paper-antmaze").targets.clip
    assert not get_preset("paper-gym").targets.clip


def test_quick_gym_is_paper_gym_semantics_at_quick_sizes() -> None:
    quick, paper, ours = get_preset("quick"), get_preset("paper-gym"), get_preset("quick-gym")
    assert ours.labels == paper.labels  # raw rewards, gamma 1, the paper's end rule
    assert (
        (ours.augment.aggregate, ours.augment.top_k)
        == ("min", 5)
        == (
            paper.augment.aggregate,
            paper.augment.top_k,
        )
    )
    assert (ours.targets.aggregate, ours.targets.top_k) == (paper.targets.aggregate, 5)
    # its own two choices: the clock of Gym's 1000-step limit and targets 300 above V(G|s);
    # paper-gym keeps the paper's state-only model and no offset
    assert ours.qrn == dataclasses.replace(quick.qrn, time_limit=1000)
    assert ours.targets == dataclasses.replace(paper.targets, delta=300.0)
    assert (paper.qrn.time_limit, paper.targets.delta) == (None, 0.0)
    assert ours.policy.hidden == quick.policy.hidden
    assert ours.policy.epochs == 200
    assert ours.iql.expectile == paper.iql.expectile == 0.7
    assert ours.iql.temperature == paper.iql.temperature == 3.0
    assert ours.iql.discount == 0.99 and ours.iql.steps == quick.iql.steps
    assert ours.evaluation.actions == "mean"
    # CORL's Gym CQL (alpha 10, no Lagrange, one-sample backup, normalised observations, no
    # floor on the penalty) at quick's sizes, not the AntMaze one
    gym_cql = paper.cql
    assert (gym_cql.cql_alpha, gym_cql.lagrange, gym_cql.backup) == (10.0, False, "single")
    for field in (
        "cql_alpha",
        "lagrange",
        "backup",
        "normalize_observations",
        "actor_learning_rate",
    ):
        assert getattr(ours.cql, field) == getattr(gym_cql, field), field
    assert ours.cql.penalty_clip_min is None and ours.cql.normalize_observations
    assert (ours.cql.critic_hidden, ours.cql.steps) == (quick.cql.critic_hidden, quick.cql.steps)
    from superb.pipeline.job import default_size

    assert default_size("hopper-medium", "quick-gym") == 200_000
    assert default_size("hopper-medium-replay", "quick-gym") is None  # the whole buffer
    assert default_size("hopper-medium", "quick") is None


def test_quick_antmaze_small_is_quick_with_the_papers_proposals_and_a_wider_policy() -> None:
    quick, paper, ours = (
        get_preset("quick"),
        get_preset("paper-antmaze"),
        get_preset("quick-antmaze-small"),
    )
    assert ours.augment.top_k == paper.augment.top_k == 5
    assert ours.policy.hidden == (512, 512) and ours.policy.epochs == quick.policy.epochs
    same = ("labels", "qrn", "targets", "iql", "evaluation")
    assert all(getattr(ours, name) == getattr(quick, name) for name in same)
    from superb.pipeline.job import default_size

    assert default_size("antmaze-medium-diverse", "quick-antmaze-small") is None  # the 1M


def test_quick_antmaze_is_the_tuned_paper_pipeline_at_a_quarter_of_its_policy_epochs() -> None:
    """Every field an SB(n) column reads is paper-antmaze's under antmaze-paper.toml's
    `tuned` overrides except the policy's epochs, so that its held-out rows can be read from
    the paper-size trials' evaluations at epoch 25; the baselines keep the small preset's."""
    from superb.pipeline.job import default_size

    spec = Path(__file__).parents[1] / "experiments" / "antmaze-paper.toml"
    overrides = tomllib.loads(spec.read_text())["settings"]["tuned"]["set"]
    ours, small = get_preset("quick-antmaze"), get_preset("quick-antmaze-small")
    tuned = apply_overrides(get_preset("paper-antmaze"), overrides)
    for name in ("labels", "qrn", "augment", "targets", "evaluation"):
        assert getattr(ours, name) == getattr(tuned, name), name
    assert ours.policy == dataclasses.replace(tuned.policy, epochs=25)
    assert (ours.iql, ours.cql, ours.dt) == (small.iql, small.cql, small.dt)
    assert default_size("antmaze-medium-diverse", "quick-antmaze") is None
