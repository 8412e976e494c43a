"""One entry point for every file format: detect it, read it, write it."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from superb.data.trajectories import Trajectories
from superb.errors import DataError, SuperbError

__all__ = ["FORMATS", "detect_format", "format_for_path", "read_dataset", "write_dataset"]

FORMATS = ("d4rl", "ogbench", "minari")


def detect_format(path: str | os.PathLike[str]) -> str | None:
    """``d4rl`` for .hdf5/.h5, ``ogbench`` for .npz, ``minari`` for a dataset folder or id."""
    from superb.data.minari_io import resolve_minari

    suffix = Path(path).suffix.lower()
    if suffix in (".hdf5", ".h5"):
        return "d4rl"
    if suffix == ".npz":
        return "ogbench"
    if Path(path).is_dir() or resolve_minari(path) is not None:
        return "minari"
    return None


def read_dataset(path: str | os.PathLike[str], fmt: str | None = None) -> Trajectories:
    fmt = fmt or detect_format(path)
    if fmt == "d4rl":
        from superb.data.d4rl_hdf5 import read_d4rl

        return read_d4rl(path)
    if fmt == "ogbench":
        from superb.data.ogbench_npz import read_ogbench

        return read_ogbench(path)
    if fmt == "minari":
        from superb.data.minari_io import read_minari

        return read_minari(path)
    if not Path(path).exists():
        raise DataError("file", "no such file or dataset", str(path))
    raise DataError("file", "unknown format (expected .hdf5, .npz or a Minari folder)", str(path))


def format_for_path(path: str | os.PathLike[str]) -> str:
    """The format a path is written in: ``d4rl`` for .hdf5/.h5, ``ogbench`` for .npz, else
    ``minari`` (a folder)."""
    suffix = Path(path).suffix.lower()
    return {".hdf5": "d4rl", ".h5": "d4rl", ".npz": "ogbench"}.get(suffix, "minari")


def write_dataset(
    path: str | os.PathLike[str],
    data: Trajectories,
    fmt: str | None = None,
    *,
    env: Any = None,
) -> str:
    """Write ``data``; the format comes from ``fmt`` or the suffix (a bare folder: Minari).

    ``env`` (a gymnasium env, Minari only) is the dataset's evaluation environment: its spec is
    written as Minari's ``env_spec`` and ``eval_env_spec`` and its spaces as the dataset's.
    """
    fmt = fmt or format_for_path(path)
    if fmt == "d4rl":
        from superb.data.d4rl_hdf5 import write_d4rl

        write_d4rl(path, data)
    elif fmt == "ogbench":
        from superb.data.ogbench_npz import write_ogbench

        write_ogbench(path, data)
    elif fmt == "minari":
        from superb.data.minari_io import write_minari

        write_minari(path, data, dataset_id=f"superb/{Path(path).name}-v0", env=env)
    else:
        raise SuperbError(f"unknown format '{fmt}' (choose from {', '.join(FORMATS)})")
    return fmt
