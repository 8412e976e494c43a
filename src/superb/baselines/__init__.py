"""Comparison baselines that are not supervised RL: value-based offline RL (IQL)."""

from superb.baselines.iql import (
    IQLConfig,
    IQLModel,
    act,
    expectile_loss,
    iql_preset,
    load_iql,
    q_value,
    read_iql_metadata,
    save_iql,
    train_iql,
    train_iql_on,
    value,
)

__all__ = [
    "IQLConfig",
    "IQLModel",
    "act",
    "expectile_loss",
    "iql_preset",
    "load_iql",
    "q_value",
    "read_iql_metadata",
    "save_iql",
    "train_iql",
    "train_iql_on",
    "value",
]
