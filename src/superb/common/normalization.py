"""Input normalisation statistics shared by the return model and the agents."""

from __future__ import annotations

import numpy as np

__all__ = ["STD_FLOOR", "mean_std"]

STD_FLOOR = 1e-6  # a feature with a smaller spread is constant: it is centred, not scaled


def mean_std(values: np.ndarray, enabled: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation over the first axis (in the input's precision), a std
    below :data:`STD_FLOOR` replaced by 1 so that unseen values stay finite; zeros and ones
    (no normalisation) when not ``enabled``."""
    if not enabled:
        return np.zeros(values.shape[1:]), np.ones(values.shape[1:])
    mean = values.mean(axis=0)
    std = values.std(axis=0)
    return mean, np.where(std < STD_FLOOR, 1.0, std)
