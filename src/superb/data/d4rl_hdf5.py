"""D4RL HDF5 files: read and write.

Layout: top-level datasets ``observations, actions, rewards, terminals, timeouts``, optional
``next_observations`` and any ``infos/*`` (and other) per-step datasets, which become
``extras`` keyed by their HDF5 path. Episode boundaries are ``terminals | timeouts`` plus
every step whose ``next_observations`` differs from the following ``observations``: D4RL
AntMaze's timeouts are out of sync with the data, which jumps (teleports) between episodes
where no flag says so. Those repaired boundaries are timeouts; their number is recorded in the
metadata (``boundaries_added``).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from superb.common.atomic import atomic_path
from superb.data.trajectories import Trajectories
from superb.errors import DataError

__all__ = ["find_jumps", "read_d4rl", "write_d4rl"]

REQUIRED = ("observations", "actions", "rewards")
CORE = (*REQUIRED, "terminals", "timeouts", "next_observations")


def find_jumps(
    observations: np.ndarray, next_observations: np.ndarray, atol: float = 1e-5
) -> np.ndarray:
    """Steps ``i`` whose ``next_observations[i]`` is not ``observations[i + 1]`` (last: False)."""
    jumps = np.zeros(observations.shape[0], dtype=bool)
    diff = np.abs(next_observations[:-1].astype(np.float64) - observations[1:])
    scale = atol * (1.0 + np.abs(observations[1:]))
    jumps[:-1] = (diff > scale).reshape(diff.shape[0], -1).any(axis=1)
    return jumps


def _read_arrays(path: Path) -> dict[str, np.ndarray]:
    import h5py

    try:
        handle = h5py.File(path, "r")
    except FileNotFoundError:
        raise DataError("file", "no such file", str(path)) from None
    except OSError:
        raise DataError(
            "file", "not a readable HDF5 file (truncated or corrupt)", str(path)
        ) from None
    arrays: dict[str, np.ndarray] = {}
    with handle:
        if "superb" in handle.attrs:
            arrays["__superb__"] = np.asarray(str(handle.attrs["superb"]))

        def visit(name: str, node: object) -> None:
            if isinstance(node, h5py.Dataset):
                if node.ndim == 0:
                    raise DataError(name, "is a scalar, expected one entry per step", str(path))
                if node.dtype.kind == "O":
                    raise DataError(name, "holds variable-length/object data", str(path))
                try:
                    arrays[name] = node[()]
                except OSError:
                    raise DataError(name, "cannot be read (truncated file?)", str(path)) from None

        handle.visititems(visit)
    return arrays


def read_d4rl(path: str | os.PathLike[str], *, repair_boundaries: bool = True) -> Trajectories:
    """Read a D4RL HDF5 file. Errors name the file and the field."""
    path = Path(path)
    arrays = _read_arrays(path)
    try:
        for key in REQUIRED:
            if key not in arrays:
                raise DataError(key, "missing")
        n = len(arrays["observations"])
        terminals = arrays.get("terminals")
        timeouts = arrays.get("timeouts")
        next_observations = arrays.get("next_observations")
        added = 0
        if repair_boundaries and next_observations is not None and n > 1:
            if next_observations.shape != arrays["observations"].shape:
                raise DataError(
                    "next_observations",
                    f"has shape {next_observations.shape}, expected "
                    f"{arrays['observations'].shape} (as 'observations')",
                )
            flags = np.zeros(n, dtype=bool)
            for flag in (terminals, timeouts):
                if flag is not None and flag.shape == (n,):
                    flags |= flag.astype(bool)
            jumps = find_jumps(arrays["observations"], next_observations)
            new = jumps & ~flags
            added = int(new.sum())
            if added:
                timeouts = (np.zeros(n, bool) if timeouts is None else timeouts.astype(bool)) | new
        superb = arrays.pop("__superb__", None)
        extras = {k: v for k, v in arrays.items() if k not in CORE}
        data = Trajectories.from_arrays(
            observations=arrays["observations"],
            actions=arrays["actions"],
            rewards=arrays["rewards"],
            terminals=terminals,
            timeouts=timeouts,
            next_observations=next_observations,
            extras=extras,
            metadata={"format": "d4rl", "source": str(path), "boundaries_added": added}
            | ({"superb": str(superb)} if superb is not None else {}),
        )
    except DataError as error:
        raise error.with_source(str(path)) from None
    return data


def write_d4rl(path: str | os.PathLike[str], data: Trajectories) -> None:
    """Write ``data`` as a D4RL HDF5 file (atomically). Extras keep their HDF5 paths."""
    import h5py

    with atomic_path(path) as tmp, h5py.File(tmp, "w") as handle:
        handle.create_dataset("observations", data=data.observations, compression="gzip")
        handle.create_dataset("actions", data=data.actions, compression="gzip")
        handle.create_dataset("rewards", data=data.rewards)
        handle.create_dataset("terminals", data=data.terminals)
        handle.create_dataset("timeouts", data=data.timeouts)
        if data.next_observations is not None:
            handle.create_dataset(
                "next_observations", data=data.next_observations, compression="gzip"
            )
        for key, value in data.extras.items():
            handle.create_dataset(key, data=value)
        if "superb" in data.metadata:
            handle.attrs["superb"] = data.metadata["superb"]
