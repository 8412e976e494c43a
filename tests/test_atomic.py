"""Atomic writes: whole files or none, with the mode any new file gets under the umask."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from superb.common.atomic import atomic_path, write_text


@pytest.mark.parametrize("umask", [0o022, 0o027, 0o077])
def test_written_files_respect_the_umask(tmp_path: Path, umask: int) -> None:
    old = os.umask(umask)
    try:
        write_text(tmp_path / "a.json", "{}")
        with_open = tmp_path / "b.json"
        with_open.write_text("{}")  # what an ordinary open() gives
    finally:
        os.umask(old)
    mode = stat.S_IMODE((tmp_path / "a.json").stat().st_mode)
    assert mode == 0o666 & ~umask == stat.S_IMODE(with_open.stat().st_mode)


def test_a_failed_write_leaves_nothing(tmp_path: Path) -> None:
    target = tmp_path / "results.json"
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("killed")
    assert list(tmp_path.iterdir()) == []
