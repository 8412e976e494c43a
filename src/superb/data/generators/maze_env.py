"""Two fixes to OGBench's and Gymnasium-Robotics' maze envs, used by the generators and by
evaluation: seeded start/goal noise, and clean-up of the maze XML files they leave behind."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["PositionNoise", "discard_maze_xml", "seed_position_noise"]


class PositionNoise:
    """Replaces an OGBench maze's ``add_noise`` (global ``np.random``) with the same law,
    U(-half_width, half_width) in x and y, drawn from its own generator ``rng``."""

    def __init__(self, half_width: float) -> None:
        self.half_width = half_width
        self.rng: np.random.Generator = np.random.default_rng(0)

    def __call__(self, xy: Sequence[float]) -> tuple[float, float]:
        dx, dy = self.rng.uniform(-self.half_width, self.half_width, size=2)
        return xy[0] + float(dx), xy[1] + float(dy)


def seed_position_noise(env: Any, seed: int) -> PositionNoise | None:
    """Give an OGBench maze env its own seeded start/goal noise; the noise object (None when
    the env has no such noise).

    OGBench's mazes draw that noise from the global ``np.random`` (``U(-noise, noise) *
    maze_unit / 4``), so results would depend on what ran before in the process.
    """
    unwrapped = env.unwrapped
    if not (hasattr(unwrapped, "add_noise") and hasattr(unwrapped, "_noise")):
        return None
    noise = PositionNoise(unwrapped._noise * unwrapped._maze_unit / 4)
    noise.rng = np.random.default_rng(seed)
    unwrapped.add_noise = noise
    return noise


def discard_maze_xml(env: Any) -> Any:
    """Delete the maze XML the env was built from, when it is a file in the temp folder; ``env``.

    OGBench (``tmpXXXX.xml``) and Gymnasium-Robotics (``ant_maze<time>.xml``) write a fresh XML
    to the temp folder for every maze env they make and never remove it. MuJoCo has compiled
    the model by the time the env exists, so the file is not read again; without this every
    evaluation episode leaves one behind. Files outside the temp folder (package assets) are
    never touched.
    """
    unwrapped = env.unwrapped
    for attribute in ("fullpath", "tmp_xml_file_path"):
        path = getattr(unwrapped, attribute, None)
        if not isinstance(path, str) or not path.endswith(".xml"):
            continue
        if os.path.dirname(os.path.abspath(path)) == os.path.abspath(tempfile.gettempdir()):
            with contextlib.suppress(FileNotFoundError):
                os.remove(path)
    return env
