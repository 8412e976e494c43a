"""The README's library example runs as written (at a tiny size)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def test_library_example_runs(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SUPERB_DATA", str(tmp_path))
    text = README.read_text(encoding="utf-8")
    section = text[text.index("## As a library") :]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    code = code.replace("size=200_000", "size=2_000").replace("epochs=4", "epochs=1")
    code = code.replace("hidden=(256,) * 3", "hidden=(16,)")
    namespace: dict = {}
    exec(compile(code, "README.md", "exec"), namespace)
    result = namespace["result"]
    assert len(result.labels) == 4 and len(result.models) == 4
    assert (result.labels[3] >= result.labels[0] - 1e-9).all()  # augmentation only adds
    assert np.isfinite(result.labels[3]).all()
