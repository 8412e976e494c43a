"""Progress bars that read well both on a terminal and in a log file.

On a terminal, ordinary live tqdm bars. Without one (CI, ``nohup``, a cluster job's log), a
bar redraws at most every :data:`LOG_INTERVAL` seconds, so a long stage writes a few lines
instead of one per update; a bar's first and last states are always written.
"""

from __future__ import annotations

import sys
from collections.abc import Iterable
from typing import Any

__all__ = ["LOG_INTERVAL", "progress_bar"]

LOG_INTERVAL = 30.0  # seconds between redraws when stderr is not a terminal


def _terminal() -> bool:
    stream = sys.stderr
    return bool(getattr(stream, "isatty", lambda: False)())


def progress_bar(iterable: Iterable[Any] | None = None, **options: Any) -> Any:
    """``tqdm(iterable, **options)``, throttled to one redraw per :data:`LOG_INTERVAL` seconds
    (and plain ASCII) when stderr is not a terminal."""
    from tqdm.auto import tqdm

    if not _terminal():
        options.setdefault("mininterval", LOG_INTERVAL)
        options.setdefault("maxinterval", 2 * LOG_INTERVAL)
        options.setdefault("ascii", True)
    return tqdm(iterable, **options)
