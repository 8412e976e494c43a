"""Argument checks shared by the generators (one-line :class:`SuperbError` messages)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from superb.errors import SuperbError


def require_choice(name: str, value: object, choices: Sequence[str]) -> str:
    if value not in choices:
        raise SuperbError(f"unknown {name} {value!r}; choose one of {', '.join(choices)}")
    return str(value)


def require_int(name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise SuperbError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def require_noise(value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not 0 <= value < math.inf:
        raise SuperbError(f"noise must be a finite number >= 0, got {value!r}")
    return float(value)
