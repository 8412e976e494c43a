"""Clean-up of the maze XML files that OGBench and Gymnasium-Robotics leave behind."""

from __future__ import annotations

import contextlib
import os
import tempfile
from typing import Any

__all__ = ["discard_maze_xml"]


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
