"""Independent seeds for the stages of a run, derived from the run's seed."""

from __future__ import annotations

import numpy as np

__all__ = ["stage_seed"]


def stage_seed(seed: int, *stage: int) -> int:
    """An independent 31-bit seed for a pipeline stage, derived from the run's seed."""
    return int(np.random.SeedSequence([seed, *stage]).generate_state(1)[0] >> 1)
