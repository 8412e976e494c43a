"""D4RL HDF5 files: read and write.

Layout: top-level datasets ``observations, actions, rewards, terminals, timeouts``, optional
``next_observations`` and any ``infos/*`` (and other) per-step datasets, which become
``extras`` keyed by their HDF5 path. Episode boundaries are ``terminals | timeouts`` plus
every step whose ``next_observations`` differs from the following ``observations``: D4RL
AntMaze's timeouts are out of sync with the data, which jumps (teleports) between episodes
where no flag says so. Those repaired boundaries are timeouts; their number is recorded in the
metadata (``boundaries_added``), and a warning is logged when they are more than
:data:`JUMP_WARNING_FRACTION` of the steps.

D4RL files always hold rewards. A file this package wrote from data without rewards (a raw
OGBench file) carries the attribute ``has_rewards = False``, which reading restores into
``metadata['has_rewards']``.
"""

from __future__ import annotations

import logging
import math
import os
from pathlib import Path

import numpy as np

from superb.common.atomic import atomic_path
from superb.data.files import MAX_COMPRESSION_RATIO, human_bytes, read_head
from superb.data.trajectories import Trajectories
from superb.errors import DataError

__all__ = ["JUMP_WARNING_FRACTION", "find_jumps", "read_d4rl", "write_d4rl"]

log = logging.getLogger(__name__)

REQUIRED = ("observations", "actions", "rewards")
CORE = (*REQUIRED, "terminals", "timeouts", "next_observations")

# Real out-of-sync data (D4RL AntMaze) jumps about once per 1000-step episode, 0.1% of the
# steps. Ten times that means episodes of under 100 steps made of nothing but repairs: more
# likely ``next_observations`` is not the successor observation at all (another quantity,
# shuffled rows, other normalisation), and the data turns into one-step episodes. Still only a
# warning: some data really is like that.
JUMP_WARNING_FRACTION = 0.01


def find_jumps(
    observations: np.ndarray, next_observations: np.ndarray, atol: float = 1e-5
) -> np.ndarray:
    """Steps ``i`` whose ``next_observations[i]`` is not ``observations[i + 1]`` (last: False)."""
    jumps = np.zeros(observations.shape[0], dtype=bool)
    with np.errstate(all="ignore"):  # inf/nan/huge values are reported by validation
        diff = np.abs(next_observations[:-1].astype(np.float64) - observations[1:])
        scale = atol * (1.0 + np.abs(observations[1:]))
    features = math.prod(diff.shape[1:])  # 0 features: no jumps (validation rejects them)
    jumps[:-1] = (diff > scale).reshape(diff.shape[0], features).any(axis=1)
    return jumps


def _read_arrays(path: Path) -> dict[str, np.ndarray]:
    import h5py

    read_head(path)  # missing or unreadable (permissions) is not "corrupt"
    file_size = path.stat().st_size
    try:
        handle = h5py.File(path, "r")
    except OSError:
        raise DataError(
            "file", "not a readable HDF5 file (truncated or corrupt)", str(path)
        ) from None
    arrays: dict[str, np.ndarray] = {}
    with handle:
        if "superb" in handle.attrs:
            arrays["__superb__"] = np.asarray(str(handle.attrs["superb"]))
        if "has_rewards" in handle.attrs:
            arrays["__has_rewards__"] = np.asarray(bool(handle.attrs["has_rewards"]))

        def visit(name: str, node: object) -> None:
            if isinstance(node, h5py.Dataset):
                if node.ndim == 0:
                    raise DataError(name, "is a scalar, expected one entry per step", str(path))
                if node.dtype.kind == "O":
                    raise DataError(name, "holds variable-length/object data", str(path))
                # Check the claimed size before numpy allocates it: no file holds more than
                # MAX_COMPRESSION_RATIO bytes of chunked (compressible) data per byte, nor
                # more than one byte of contiguous data per byte. External and virtual
                # datasets keep their data in other files.
                nbytes = math.prod(node.shape) * node.dtype.itemsize
                limit = file_size * (MAX_COMPRESSION_RATIO if node.chunks else 1)
                if node.external or node.is_virtual:
                    limit = math.inf
                what = f"shape {node.shape} of {node.dtype} ({human_bytes(nbytes)})"
                if nbytes > limit:
                    raise DataError(
                        name,
                        f"claims {what}, more than a file of {human_bytes(file_size)} can "
                        "hold: the file is corrupt",
                        str(path),
                    )
                try:
                    arrays[name] = node[()]
                except MemoryError:
                    raise DataError(name, f"{what} does not fit in memory", str(path)) from None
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
        if (
            repair_boundaries
            and next_observations is not None
            and n > 1
            # non-numbers: validation below names the field
            and next_observations.dtype.kind in "biuf"
            and arrays["observations"].dtype.kind in "biuf"
        ):
            if next_observations.shape != arrays["observations"].shape:
                raise DataError(
                    "next_observations",
                    f"has shape {next_observations.shape}, expected "
                    f"{arrays['observations'].shape} (as 'observations')",
                )
            usable = [
                flag
                for flag in (terminals, timeouts)
                if flag is not None and flag.shape == (n,) and flag.dtype.kind in "biuf"
            ]  # a malformed flag is reported by validation below
            flags = np.zeros(n, dtype=bool)
            for flag in usable:
                flags |= flag != 0
            new = find_jumps(arrays["observations"], next_observations) & ~flags
            added = int(new.sum())
            if added and timeouts is None:
                timeouts = new
            elif added and any(flag is timeouts for flag in usable):
                timeouts = np.where(new, True, timeouts)  # other values stay for validation
        superb = arrays.pop("__superb__", None)
        has_rewards = bool(arrays.pop("__has_rewards__", True))
        extras = {k: v for k, v in arrays.items() if k not in CORE}
        data = Trajectories.from_arrays(
            observations=arrays["observations"],
            actions=arrays["actions"],
            rewards=arrays["rewards"],
            terminals=terminals,
            timeouts=timeouts,
            next_observations=next_observations,
            extras=extras,
            metadata={
                "format": "d4rl",
                "source": str(path),
                "boundaries_added": added,
                "has_rewards": has_rewards,
            }
            | ({"superb": str(superb)} if superb is not None else {}),
        )
    except DataError as error:
        raise error.with_source(str(path)) from None
    if added > JUMP_WARNING_FRACTION * n:
        log.warning(
            "%s: next_observations differs from the following step's observations at %d of %d "
            "steps (%.1f%%) where no terminal or timeout says so; each became an episode "
            "boundary (boundaries_added). Check that next_observations holds each step's "
            "successor.",
            path,
            added,
            n,
            100 * added / n,
        )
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
        if data.metadata.get("has_rewards") is False:  # the rewards are placeholder zeros
            handle.attrs["has_rewards"] = False
