"""Facts about files that every reader checks before its format library sees them."""

from __future__ import annotations

import os

from superb.errors import DataError

__all__ = ["MAX_COMPRESSION_RATIO", "human_bytes", "read_head"]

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
