"""One entry point for every file format: detect it, read it, write it."""

from __future__ import annotations

import os
from pathlib import Path

from superb.data.trajectories import Trajectories
from superb.errors import DataError, SuperbError

__all__ = [
    "FORMATS",
    "MAX_COMPRESSION_RATIO",
    "detect_format",
    "human_bytes",
    "read_dataset",
    "read_head",
    "write_dataset",
]

FORMATS = ("d4rl", "ogbench", "minari")

# No file can hold more than this many bytes of array data per byte stored: deflate (gzip,
# zip) tops out near 1032:1, and HDF5's other built-in filters (lzf, szip) compress less. A
# header claiming more is corrupt; believing it would make numpy allocate terabytes.
MAX_COMPRESSION_RATIO = 1100


def read_head(path: str | os.PathLike[str], size: int = 8) -> bytes:
    """The first ``size`` bytes of ``path``: proof that it can be read at all.

    Raises a :class:`DataError` naming the file when it is missing, a folder or unreadable
    (``cannot read: Permission denied``), before any format library reports it as corrupt.
    """
    try:
        with open(path, "rb") as handle:
            return handle.read(size)
    except FileNotFoundError:
        raise DataError("file", "no such file", str(path)) from None
    except IsADirectoryError:
        raise DataError("file", "is a folder, not a file", str(path)) from None
    except OSError as error:
        raise DataError("file", f"cannot read: {error.strerror or error}", str(path)) from None


def human_bytes(count: int) -> str:
    """``123 bytes``, ``4.5 KB``, ``12.0 TB`` (powers of 1000)."""
    if count < 1000:
        return f"{count} bytes"
    value, unit = float(count), "bytes"
    for unit in ("KB", "MB", "GB", "TB", "PB", "EB"):  # noqa: B007 (the last one is kept)
        value /= 1000
        if value < 1000:
            break
    return f"{value:.1f} {unit}"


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


def write_dataset(path: str | os.PathLike[str], data: Trajectories, fmt: str | None = None) -> str:
    """Write ``data``; the format comes from ``fmt`` or the suffix (a bare folder: Minari)."""
    suffix = Path(path).suffix.lower()
    fmt = fmt or {".hdf5": "d4rl", ".h5": "d4rl", ".npz": "ogbench"}.get(suffix, "minari")
    if fmt == "d4rl":
        from superb.data.d4rl_hdf5 import write_d4rl

        write_d4rl(path, data)
    elif fmt == "ogbench":
        from superb.data.ogbench_npz import write_ogbench

        write_ogbench(path, data)
    elif fmt == "minari":
        from superb.data.minari_io import write_minari

        write_minari(path, data, dataset_id=f"superb/{Path(path).name}-v0")
    else:
        raise SuperbError(f"unknown format '{fmt}' (choose from {', '.join(FORMATS)})")
    return fmt
