"""Strict JSON: what the project writes parses with any JSON parser (no NaN or Infinity)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from superb.errors import SuperbError

__all__ = ["dumps", "read_json", "strict_json"]


def strict_json(value: Any) -> Any:
    """``value`` with every NaN or infinite float replaced by None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: strict_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict_json(v) for v in value]
    return value


def dumps(value: Any, **options: Any) -> str:
    """``json.dumps`` of :func:`strict_json` (sorted keys); never writes NaN."""
    return json.dumps(strict_json(value), sort_keys=True, allow_nan=False, **options)


def read_json(path: Path, missing: str) -> Any:
    """The JSON value in ``path``; a one-line :class:`SuperbError` naming the file when it is
    missing (``missing`` says what that means), unreadable, not UTF-8 or not JSON."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (FileNotFoundError, NotADirectoryError):
        raise SuperbError(f"{path}: no such file ({missing})") from None
    except OSError as error:
        raise SuperbError(f"{path}: cannot read: {error.strerror}") from None
    except UnicodeDecodeError:
        raise SuperbError(f"{path}: not UTF-8 text") from None
    except json.JSONDecodeError as error:
        raise SuperbError(f"{path}: not valid JSON ({error.msg})") from None
