"""The Trajectories data model: boundaries, views, and one-line validation errors."""

from __future__ import annotations

import numpy as np
import pytest

from superb.data import Trajectories
from superb.errors import DataError


def _arrays(n: int = 6) -> dict[str, np.ndarray]:
    terminals = np.zeros(n, dtype=bool)
    timeouts = np.zeros(n, dtype=bool)
    terminals[2] = True  # episode 0: steps 0..2 (terminal)
    timeouts[n - 1] = True  # episode 1: steps 3..n-1 (timeout)
    return {
        "observations": np.arange(n * 2, dtype=np.float32).reshape(n, 2),
        "actions": np.linspace(-1, 1, n).astype(np.float32),
        "rewards": np.arange(n, dtype=np.float64),
        "terminals": terminals,
        "timeouts": timeouts,
    }


def test_boundaries_from_flags_and_views() -> None:
    data = Trajectories.from_arrays(**_arrays())
    assert data.num_steps == 6 and data.num_episodes == 2
    assert data.episode_starts.tolist() == [0, 3, 6]
    assert data.episode_lengths.tolist() == [3, 3]
    assert data.episode_ids.tolist() == [0, 0, 0, 1, 1, 1]
    assert data.is_last.tolist() == [False, False, True, False, False, True]
    second = data.episode(1)
    assert second.num_steps == 3 and second.num_episodes == 1
    assert second.rewards.tolist() == [3.0, 4.0, 5.0]
    assert second.timeouts.tolist() == [False, False, True]
    assert [e.num_steps for e in data.episodes()] == [3, 3]
    assert data.episode(-1).rewards.tolist() == [3.0, 4.0, 5.0]
    with pytest.raises(IndexError):
        data.episode(2)


def test_immutable() -> None:
    data = Trajectories.from_arrays(**_arrays())
    with pytest.raises(ValueError):
        data.rewards[0] = 1.0
    with pytest.raises(AttributeError):
        data.rewards = np.zeros(6)  # type: ignore[misc]
    with pytest.raises(TypeError):
        data.extras["x"] = np.zeros(6)  # type: ignore[index]


def test_unflagged_final_step_becomes_timeout() -> None:
    arrays = _arrays()
    arrays["timeouts"][-1] = False
    data = Trajectories.from_arrays(**arrays)
    assert data.timeouts[-1] and not data.terminals[-1]
    assert data.num_episodes == 2


def test_terminal_wins_over_timeout() -> None:
    arrays = _arrays()
    arrays["timeouts"][2] = True  # both flags on step 2
    data = Trajectories.from_arrays(**arrays)
    assert data.terminals[2] and not data.timeouts[2]


def test_explicit_episode_starts() -> None:
    arrays = _arrays()
    arrays["terminals"][:] = False
    arrays["timeouts"][:] = False
    data = Trajectories.from_arrays(**arrays, episode_starts=np.array([0, 2, 5]))
    assert data.episode_lengths.tolist() == [2, 3, 1]
    assert data.timeouts.tolist() == [False, True, False, False, True, True]


def test_successor_observations() -> None:
    arrays = _arrays()
    data = Trajectories.from_arrays(**arrays)
    successors = data.successor_observations()
    obs = arrays["observations"]
    np.testing.assert_array_equal(successors[[0, 1, 3, 4]], obs[[1, 2, 4, 5]])
    np.testing.assert_array_equal(successors[[2, 5]], obs[[2, 5]])  # stand-ins
    nxt = obs + 100
    with_next = Trajectories.from_arrays(**arrays, next_observations=nxt)
    successors = with_next.successor_observations()
    np.testing.assert_array_equal(successors[[2, 5]], nxt[[2, 5]])
    np.testing.assert_array_equal(successors[[0, 1]], obs[[1, 2]])


def test_integer_flags_are_accepted() -> None:
    arrays = _arrays()
    arrays["terminals"] = arrays["terminals"].astype(np.float32)
    arrays["timeouts"] = arrays["timeouts"].astype(np.int8)
    data = Trajectories.from_arrays(**arrays)
    assert data.terminals.dtype == bool and data.episode_starts.tolist() == [0, 3, 6]


def _case(**changes: object) -> dict[str, object]:
    arrays: dict[str, object] = dict(_arrays())
    arrays.update(changes)
    return arrays


BAD_CASES = [
    ("rewards", _case(rewards=np.arange(5.0)), "field 'rewards': has 5 steps, expected 6"),
    ("actions", _case(actions=np.zeros((7, 2))), "field 'actions': has 7 steps, expected 6"),
    (
        "nan reward",
        _case(rewards=np.array([0, 1, np.nan, 3, 4, 5.0])),
        "field 'rewards': contains nan at step 2",
    ),
    (
        "inf observation",
        _case(observations=np.array([[0, 0]] * 4 + [[np.inf, 0]] * 2, dtype=np.float32)),
        "field 'observations': contains inf at step 4",
    ),
    (
        "empty",
        _case(
            observations=np.zeros((0, 2)),
            actions=np.zeros(0),
            rewards=np.zeros(0),
            terminals=np.zeros(0, bool),
            timeouts=np.zeros(0, bool),
        ),
        "field 'observations': the dataset is empty",
    ),
    (
        "string rewards",
        _case(rewards=np.array(["a"] * 6)),
        "field 'rewards': must hold numbers, found dtype <U1",
    ),
    (
        "object actions",
        _case(actions=np.array([None] * 6, dtype=object)),
        "field 'actions': must hold numbers, found dtype object",
    ),
    (
        "rank-1 observations",
        _case(observations=np.zeros(6)),
        "field 'observations': must have rank 2",
    ),
    ("rank-2 rewards", _case(rewards=np.zeros((6, 1))), "field 'rewards': must have rank 1"),
    (
        "flag values",
        _case(terminals=np.array([0, 0, 2, 0, 0, 1])),
        "field 'terminals': must be boolean or 0/1, found 2 at step 2",
    ),
    (
        "next_observations shape",
        _case(next_observations=np.zeros((6, 3))),
        "field 'next_observations': has per-step shape (3,), expected (2,)",
    ),
    (
        "rank-3 observations",
        _case(observations=np.zeros((6, 2, 2))),
        "field 'observations': must have rank 2 (steps, features), found shape (6, 2, 2): "
        "flatten image/array observations first",
    ),
    (
        "rank-3 next_observations",
        _case(next_observations=np.zeros((6, 2, 1))),
        "field 'next_observations': must have rank 2 (steps, features), found shape (6, 2, 1): "
        "flatten image/array observations first",
    ),
    (
        "no observation features",
        _case(observations=np.zeros((6, 0))),
        "field 'observations': has no features (shape (6, 0))",
    ),
    (
        "no action columns",
        _case(actions=np.zeros((6, 0))),
        "field 'actions': has no features (shape (6, 0))",
    ),
    (
        "reward beyond float32",
        _case(rewards=np.array([0, 1, 2, -1e39, 4, 5.0])),
        "field 'rewards': has -1e+39 at step 3, beyond the float32 range "
        "(magnitude at most 3.40282e+38)",
    ),
    (
        "observation beyond float32",
        _case(observations=np.array([[0, 0]] * 5 + [[0, 9.9e301]])),
        "field 'observations': has 9.9e+301 at step 5, beyond the float32 range",
    ),
    (
        "action beyond float32",
        _case(actions=np.array([0, 1e300, 0, 0, 0, 0.0])),
        "field 'actions': has 1e+300 at step 1, beyond the float32 range",
    ),
    (
        "next_observation beyond float32",
        _case(next_observations=np.array([[0, 0]] * 2 + [[-5e38, 0]] * 4)),
        "field 'next_observations': has -5e+38 at step 2, beyond the float32 range",
    ),
]


@pytest.mark.parametrize(("name", "arrays", "message"), BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_validation_errors(name: str, arrays: dict[str, object], message: str) -> None:
    with pytest.raises(DataError) as info:
        Trajectories.from_arrays(**arrays)  # type: ignore[arg-type]
    text = str(info.value)
    assert message in text, text
    assert "\n" not in text


def test_zero_length_episode() -> None:
    with pytest.raises(DataError, match="field 'episode_starts': episode 1 has length 0"):
        Trajectories.from_arrays(**_arrays(), episode_starts=np.array([0, 3, 3, 6]))


def test_flag_inside_episode() -> None:
    with pytest.raises(DataError, match="field 'terminals': step 2 ends an episode"):
        Trajectories.from_arrays(**_arrays(), episode_starts=np.array([0, 4]))


def test_error_names_source() -> None:
    error = DataError("rewards", "contains nan at step 2").with_source("data/x.hdf5")
    assert str(error) == "data/x.hdf5: field 'rewards': contains nan at step 2"


def test_float32_extremes_are_accepted() -> None:
    """The float32 range itself is fine, in float64 and float32 arrays alike."""
    top = float(np.finfo(np.float32).max)
    data = Trajectories.from_arrays(**_case(rewards=np.array([top, -top, 0, 0, 0, 0])))
    assert data.rewards[0] == top
    Trajectories.from_arrays(**_case(rewards=np.full(6, top, dtype=np.float32)))


def test_with_rewards_records_that_the_data_has_rewards() -> None:
    data = Trajectories.from_arrays(**_arrays(), metadata={"has_rewards": False})
    assert data.with_rewards(np.ones(6)).metadata["has_rewards"] is True
    with pytest.raises(DataError, match="field 'rewards': has 1e\\+39 at step 0, beyond"):
        data.with_rewards(np.array([1e39, 0, 0, 0, 0, 0]))


def test_fingerprint_tells_apart_data_that_differ_in_any_field_training_reads() -> None:
    base = _arrays()
    data = Trajectories.from_arrays(**base)
    copy = Trajectories.from_arrays(**{k: v.copy() for k, v in base.items()}, metadata={"x": 1})
    assert len(data.fingerprint()) == 16 and copy.fingerprint() == data.fingerprint()
    assert data.with_metadata(source="elsewhere").fingerprint() == data.fingerprint()
    changed = []
    for name in ("observations", "actions", "rewards"):
        arrays = {k: v.copy() for k, v in base.items()}
        arrays[name].reshape(-1)[4] += 1e-6 if name == "rewards" else 1
        changed.append(Trajectories.from_arrays(**arrays))
    moved = {**base, "terminals": np.roll(base["terminals"], 1)}  # episode 0 ends a step later
    changed.append(Trajectories.from_arrays(**moved))
    as_timeout = {
        **base,
        "terminals": np.zeros(6, bool),
        "timeouts": base["terminals"] | base["timeouts"],
    }
    changed.append(Trajectories.from_arrays(**as_timeout))  # the same ends, other flags
    # recorded successors, and one of them (the terminal step 2's) another
    successors = np.roll(base["observations"], -1, axis=0)
    changed.append(Trajectories.from_arrays(**base, next_observations=successors))
    other = successors.copy()
    other[2] += 1
    changed.append(Trajectories.from_arrays(**base, next_observations=other))
    # both episodes one recorded trajectory (a success split had cut it); the default
    # (every episode its own trajectory) written out is the same data
    changed.append(data.with_trajectory_starts([0, 6]))
    assert data.with_trajectory_starts([0, 3, 6]).fingerprint() == data.fingerprint()
    prints = {d.fingerprint() for d in changed}
    assert len(prints) == len(changed) and data.fingerprint() not in prints
