"""Progress bars: live on a terminal, a few lines in a log file."""

from __future__ import annotations

import io
import sys

import pytest

from superb.common.progress import progress_bar


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def _redraws(stream: io.StringIO, monkeypatch: pytest.MonkeyPatch) -> int:
    monkeypatch.setattr(sys, "stderr", stream)
    # on a terminal, redraw on every update (tqdm's default is 0.1 s): the count shows it
    live = {"mininterval": 0.0, "miniters": 1} if stream.isatty() else {}
    bar = progress_bar(total=20_000, desc="work", **live)
    for i in range(20_000):
        bar.update(1)
        bar.set_postfix(step=i, refresh=False)
    bar.close()
    return sum(1 for line in stream.getvalue().replace("\r", "\n").splitlines() if line.strip())


def test_a_log_file_gets_a_few_lines_and_a_terminal_live_updates(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    assert _redraws(io.StringIO(), monkeypatch) <= 3  # first state, maybe one more, the end
    assert _redraws(_Terminal(), monkeypatch) > 100
