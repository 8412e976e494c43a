"""Strict JSON: what the project writes parses with any JSON parser (no NaN or Infinity)."""

from __future__ import annotations

import json
import math
from typing import Any

__all__ = ["dumps", "strict_json"]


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
