"""The trajectory data model: flat per-step arrays plus episode boundaries.

Every dataset format is read into one immutable :class:`Trajectories`; every later stage
(returns, augmentation, policies) works on its flat arrays, so no stage loops over episodes in
Python.

Episode semantics. Episode ``e`` covers steps ``episode_starts[e] : episode_starts[e + 1]``.
Its last step is either *terminal* (the environment ended: nothing follows, the return after
it is zero) or a *timeout* (the episode was cut short: the state after it still has a value,
which return computations may bootstrap). When a step is flagged both, terminal wins.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

import numpy as np

from superb.errors import DataError

__all__ = ["Trajectories"]


def _frozen(array: np.ndarray) -> np.ndarray:
    array = np.asarray(array)
    if array.flags.writeable:
        array = array.view()
        array.flags.writeable = False
    return array


FLOAT32_MAX = float(np.finfo(np.float32).max)
# The fields :meth:`Trajectories.fingerprint` hashes: those training reads.
_FINGERPRINTED = (
    "observations",
    "actions",
    "rewards",
    "terminals",
    "timeouts",
    "episode_starts",
    "next_observations",
    "recorded_trajectory_starts",
)


def _check_numeric(name: str, array: np.ndarray, ranks: tuple[int, ...]) -> np.ndarray:
    array = np.asarray(array)
    if array.dtype == object or not (
        np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)
    ):
        raise DataError(name, f"must hold numbers, found dtype {array.dtype}")
    if array.ndim not in ranks:
        wanted = " or ".join(str(r) for r in ranks)
        if ranks == (2,):  # observations: one flat feature vector per step
            hint = ": flatten image/array observations first" if array.ndim > 2 else ""
            raise DataError(
                name, f"must have rank 2 (steps, features), found shape {array.shape}{hint}"
            )
        raise DataError(name, f"must have rank {wanted}, found shape {array.shape}")
    if array.ndim == 2 and array.shape[0] and not array.shape[1]:
        raise DataError(name, f"has no features (shape {array.shape})")
    if np.issubdtype(array.dtype, np.floating) and array.size:
        finite = np.isfinite(array)
        if not finite.all():
            bad = np.argwhere(~finite)[0]
            value = array[tuple(bad)]
            raise DataError(name, f"contains {value} at step {int(bad[0])}")
        # Everything downstream computes in float32: a larger finite value overflows there
        # (or, kept in float64, turns into absurd labels).
        if array.dtype.itemsize > 4 and (array.max() > FLOAT32_MAX or array.min() < -FLOAT32_MAX):
            bad = np.argwhere(np.abs(array) > FLOAT32_MAX)[0]
            value = array[tuple(bad)]
            raise DataError(
                name,
                f"has {value:.6g} at step {int(bad[0])}, beyond the float32 range "
                f"(magnitude at most {FLOAT32_MAX:.6g})",
            )
    return array


def _check_flags(name: str, array: np.ndarray | None, n: int) -> np.ndarray:
    if array is None:
        return np.zeros(n, dtype=bool)
    array = np.asarray(array)
    if array.ndim != 1:
        raise DataError(name, f"must have rank 1, found shape {array.shape}")
    if array.dtype == bool:
        return array
    if array.dtype == object or not (
        np.issubdtype(array.dtype, np.integer) or np.issubdtype(array.dtype, np.floating)
    ):
        raise DataError(name, f"must be boolean or 0/1, found dtype {array.dtype}")
    bad = np.flatnonzero((array != 0) & (array != 1))
    if bad.size:
        raise DataError(name, f"must be boolean or 0/1, found {array[bad[0]]} at step {bad[0]}")
    return array.astype(bool)


@dataclass(frozen=True, eq=False)
class Trajectories:
    """An offline dataset as flat per-step arrays plus episode boundaries (immutable).

    Build it with :meth:`from_arrays`, which validates every field; the constructor expects
    already-validated arrays.
    """

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminals: np.ndarray
    timeouts: np.ndarray
    episode_starts: np.ndarray
    next_observations: np.ndarray | None = None
    extras: Mapping[str, np.ndarray] = field(default_factory=dict)
    # JSON-able facts about where the data came from (format, source, boundary repairs, ...).
    metadata: Mapping[str, Any] = field(default_factory=dict)
    # The boundaries of the recorded trajectories when :meth:`terminate_at` has cut them into
    # several episodes (success states that end the task); None: every episode is one.
    trajectory_starts: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name in ("observations", "actions", "rewards", "terminals", "timeouts"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        object.__setattr__(self, "episode_starts", _frozen(self.episode_starts))
        if self.next_observations is not None:
            object.__setattr__(self, "next_observations", _frozen(self.next_observations))
        if self.trajectory_starts is not None:
            object.__setattr__(self, "trajectory_starts", _frozen(self.trajectory_starts))
        extras = {key: _frozen(value) for key, value in self.extras.items()}
        object.__setattr__(self, "extras", MappingProxyType(extras))
        object.__setattr__(self, "metadata", MappingProxyType(dict(self.metadata)))

    # ----------------------------------------------------------------- construction
    @classmethod
    def from_arrays(
        cls,
        observations: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        terminals: np.ndarray | None = None,
        timeouts: np.ndarray | None = None,
        *,
        next_observations: np.ndarray | None = None,
        episode_starts: np.ndarray | None = None,
        extras: Mapping[str, np.ndarray] | None = None,
        metadata: Mapping[str, Any] | None = None,
    ) -> Trajectories:
        """Validate arrays and build a dataset.

        Episode boundaries come from ``episode_starts`` when given, otherwise from
        ``terminals | timeouts``. A last step of an episode that carries neither flag (for
        example the final step of a D4RL file) is marked as a timeout: the data stops there,
        the environment did not. Raises :class:`DataError` naming the field and the problem.
        """
        observations = _check_numeric("observations", observations, (2,))
        n = observations.shape[0]
        if n == 0:
            raise DataError("observations", "the dataset is empty (0 steps)")
        actions = _check_numeric("actions", actions, (1, 2))
        rewards = _check_numeric("rewards", rewards, (1,))
        if np.issubdtype(rewards.dtype, np.integer):
            rewards = rewards.astype(np.float64)
        fields = {"actions": actions, "rewards": rewards}
        if next_observations is not None:
            next_observations = _check_numeric("next_observations", next_observations, (2,))
            fields["next_observations"] = next_observations
            if next_observations.shape[1:] != observations.shape[1:]:
                raise DataError(
                    "next_observations",
                    f"has per-step shape {next_observations.shape[1:]}, "
                    f"expected {observations.shape[1:]} (as 'observations')",
                )
        terminals = _check_flags("terminals", terminals, n)
        timeouts = _check_flags("timeouts", timeouts, n)
        fields |= {"terminals": terminals, "timeouts": timeouts}
        extras = dict(extras or {})
        for key, value in extras.items():
            value = np.asarray(value)
            if value.dtype == object:
                raise DataError(key, "must be a numeric or string array, found dtype object")
            if value.ndim == 0:
                raise DataError(key, "must have one entry per step, found a scalar")
            extras[key] = value
            fields[key] = value
        for name, value in fields.items():
            if value.shape[0] != n:
                raise DataError(
                    name, f"has {value.shape[0]} steps, expected {n} (as 'observations')"
                )

        ends = terminals | timeouts
        if episode_starts is None:
            starts = np.concatenate([[0], np.flatnonzero(ends[:-1]) + 1, [n]])
        else:
            starts = np.asarray(episode_starts)
            if starts.ndim != 1 or not np.issubdtype(starts.dtype, np.integer):
                raise DataError("episode_starts", "must be a 1-D integer array")
            if starts.size == 0 or starts[0] != 0:
                raise DataError("episode_starts", "must begin with 0")
            if starts[-1] != n:
                starts = np.append(starts, n)
            lengths = np.diff(starts)
            if (lengths <= 0).any():
                e = int(np.flatnonzero(lengths <= 0)[0])
                raise DataError("episode_starts", f"episode {e} has length {lengths[e]}")
            is_last = np.zeros(n, dtype=bool)
            is_last[starts[1:] - 1] = True
            inner = np.flatnonzero(ends & ~is_last)
            if inner.size:
                flag = "terminals" if terminals[inner[0]] else "timeouts"
                raise DataError(flag, f"step {inner[0]} ends an episode but is not its last step")
        starts = starts.astype(np.int64)
        last = starts[1:] - 1
        unflagged = last[~ends[last]]
        if unflagged.size:
            timeouts = timeouts.copy()
            timeouts[unflagged] = True
        timeouts = timeouts & ~terminals
        return cls(
            observations=observations,
            actions=actions,
            rewards=rewards,
            terminals=terminals,
            timeouts=timeouts,
            episode_starts=starts,
            next_observations=next_observations,
            extras=extras,
            metadata=metadata or {},
        )

    def fingerprint(self) -> str:
        """16 hex digits of a SHA-256 over what training reads (steps, flags, episode and
        trajectory boundaries; not ``extras`` or ``metadata``): runs that pool seeds on one
        dataset compare it to tell whether they saw the same data, e.g. a buffer made anew
        on another machine."""
        digest = hashlib.sha256()
        for name in _FINGERPRINTED:
            array = getattr(self, name)
            if array is None:
                digest.update(f"{name}:none;".encode())
                continue
            array = np.ascontiguousarray(array)
            digest.update(f"{name}:{array.dtype.str}:{array.shape};".encode())
            digest.update(array.tobytes())
        return digest.hexdigest()[:16]

    # ----------------------------------------------------------------- shape facts
    @property
    def num_steps(self) -> int:
        return int(self.observations.shape[0])

    def __len__(self) -> int:
        return self.num_steps

    @property
    def num_episodes(self) -> int:
        return int(self.episode_starts.size - 1)

    @property
    def episode_lengths(self) -> np.ndarray:
        return np.diff(self.episode_starts)

    @property
    def episode_ids(self) -> np.ndarray:
        """The episode index of every step."""
        return np.repeat(np.arange(self.num_episodes), self.episode_lengths)

    @property
    def recorded_trajectory_starts(self) -> np.ndarray:
        """Boundaries of the trajectories as recorded, before any success split
        (``episode_starts`` when nothing was split)."""
        if self.trajectory_starts is None:
            return self.episode_starts
        return self.trajectory_starts

    @property
    def trajectory_ids(self) -> np.ndarray:
        """The recorded trajectory of every step (episode ids when nothing was split)."""
        starts = self.recorded_trajectory_starts
        return np.repeat(np.arange(starts.size - 1), np.diff(starts))

    @property
    def steps_in_trajectory(self) -> np.ndarray:
        """Each step's index in its recorded trajectory (0 at its first step): the steps since
        the env's reset where trajectories start at resets, as D4RL's Gym episodes do."""
        starts = self.recorded_trajectory_starts
        return np.arange(self.num_steps) - np.repeat(starts[:-1], np.diff(starts))

    @property
    def is_last(self) -> np.ndarray:
        """True on the last step of every episode."""
        flags = np.zeros(self.num_steps, dtype=bool)
        flags[self.episode_starts[1:] - 1] = True
        return flags

    # ----------------------------------------------------------------- views
    def episode(self, index: int) -> Trajectories:
        """Episode ``index`` as a one-episode dataset (views, no copies)."""
        if not -self.num_episodes <= index < self.num_episodes:
            raise IndexError(f"episode {index} out of range (0..{self.num_episodes - 1})")
        index %= self.num_episodes
        lo, hi = int(self.episode_starts[index]), int(self.episode_starts[index + 1])
        part = slice(lo, hi)
        return Trajectories(
            observations=self.observations[part],
            actions=self.actions[part],
            rewards=self.rewards[part],
            terminals=self.terminals[part],
            timeouts=self.timeouts[part],
            episode_starts=np.array([0, hi - lo], dtype=np.int64),
            next_observations=None
            if self.next_observations is None
            else self.next_observations[part],
            extras={key: value[part] for key, value in self.extras.items()},
            metadata=self.metadata,
        )

    def episodes(self) -> Iterator[Trajectories]:
        for index in range(self.num_episodes):
            yield self.episode(index)

    def successor_observations(self) -> np.ndarray:
        """The observation of the state each step leads to.

        Inside an episode that is the next step's observation. After an episode's last step it
        is ``next_observations`` when the dataset has it; otherwise the last observation
        itself stands in for it (only a timeout's successor is ever evaluated, and then only
        by the ``bootstrap`` end-of-episode rule).
        """
        successors = np.empty_like(self.observations)
        successors[:-1] = self.observations[1:]
        last = self.episode_starts[1:] - 1
        if self.next_observations is not None:
            successors[last] = self.next_observations[last]
        else:
            successors[last] = self.observations[last]
        return successors

    def transition_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(observations, actions, successors, masks)`` as value-based learners take them:
        observations and successors flattened to (N, obs_dim), actions to (N, act_dim), and
        the bootstrap masks ``~terminals`` (a timeout bootstraps from its successor)."""
        actions = np.asarray(self.actions)
        if actions.ndim == 1:
            actions = actions[:, None]
        observations = np.asarray(self.observations).reshape(self.num_steps, -1)
        successors = np.asarray(self.successor_observations()).reshape(self.num_steps, -1)
        return observations, actions, successors, ~np.asarray(self.terminals)

    # ----------------------------------------------------------------- transforms
    def with_metadata(self, **facts: Any) -> Trajectories:
        """The same data with ``facts`` added to its metadata."""
        return replace(self, metadata={**self.metadata, **facts})

    def with_rewards(self, rewards: np.ndarray) -> Trajectories:
        """The same data with other rewards (validated); ``metadata['has_rewards']`` is True."""
        rewards = _check_numeric("rewards", rewards, (1,))
        if rewards.shape[0] != self.num_steps:
            raise DataError("rewards", f"has {rewards.shape[0]} steps, expected {self.num_steps}")
        return replace(
            self,
            rewards=rewards.astype(np.float64, copy=False),
            metadata={**self.metadata, "has_rewards": True},
        )

    def with_trajectory_starts(self, starts: Any) -> Trajectories:
        """The same data recorded as the trajectories that begin at ``starts`` (episode starts
        that a success split had made inside them are not among these), as a file written from
        split data keeps them."""
        starts = np.asarray(starts)
        if starts.ndim != 1 or starts.dtype.kind not in "iu" or starts.size < 2:
            raise DataError("trajectory_starts", "must be a list of at least 2 integers")
        if starts[0] != 0 or starts[-1] != self.num_steps or (np.diff(starts) <= 0).any():
            raise DataError(
                "trajectory_starts",
                f"must rise from 0 to the number of steps ({self.num_steps})",
            )
        if not (begins := np.isin(starts, self.episode_starts)).all():
            bad = int(starts[~begins][0])
            raise DataError("trajectory_starts", f"step {bad} does not begin an episode")
        return replace(self, trajectory_starts=starts.astype(np.int64))

    def terminate_at(self, steps: np.ndarray) -> Trajectories:
        """Make every step in the boolean mask ``steps`` terminal, splitting episodes there.

        The rest of an episode after such a step becomes an episode of its own. This is how a
        success state that ends the task (OGBench's ``masks``) is represented: nothing after it
        counts towards its return.
        """
        steps = np.asarray(steps, dtype=bool)
        if steps.shape != (self.num_steps,):
            raise DataError("terminals", f"mask must have shape ({self.num_steps},)")
        terminals = self.terminals | steps
        timeouts = self.timeouts & ~terminals
        cut = np.flatnonzero(steps[:-1]) + 1
        starts = np.union1d(self.episode_starts, cut).astype(np.int64)
        return replace(
            self,
            terminals=terminals,
            timeouts=timeouts,
            episode_starts=starts,
            trajectory_starts=self.recorded_trajectory_starts,
        )
