"""The run's log of scalars: evaluations and training losses as JSONL, CSV and TensorBoard.

Every record has a ``kind``: ``eval`` (one evaluation of a column's policy: score, success,
final distance, ...) or ``train`` (a training loss at a fixed interval: QRN epochs, policy
epochs, IQL chunks). ``metrics.jsonl`` is appended record by record; ``metrics.csv`` (the
evaluations only) is rewritten whole when a stage finishes. When a killed run resumes, the
records of the stage it restarts are dropped first, so no row appears twice.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from superb.common import jsonio
from superb.common.atomic import write_text
from superb.errors import SuperbError

__all__ = ["MetricsLog"]

TENSORBOARD_KEYS = ("score", "success", "final_distance", "return")


@dataclass
class MetricsLog:
    run_dir: Path
    records: list[dict[str, Any]] = field(default_factory=list)
    writer: Any = None

    def __post_init__(self) -> None:
        self.records = _read_records(self.run_dir / "metrics.jsonl")
        try:
            from tensorboardX import SummaryWriter

            self.writer = SummaryWriter(str(self.run_dir / "tensorboard"))
        except ImportError:
            self.writer = None

    @property
    def _jsonl(self) -> Path:
        return self.run_dir / "metrics.jsonl"

    def add(self, record: dict[str, Any]) -> None:
        """Append one record (``kind`` defaults to ``eval``)."""
        record = {"kind": "eval", **record}
        self.records.append(record)
        with self._jsonl.open("a", encoding="utf-8") as handle:
            handle.write(jsonio.dumps(record) + "\n")
        if self.writer is not None:
            tag = f"seed{record['seed']}/{record['column']}"
            step = record.get("epoch", record.get("step", 0))
            keys = TENSORBOARD_KEYS if record["kind"] == "eval" else sorted(record)
            for key in keys:
                value = record.get(key)
                scalar = isinstance(value, float) and math.isfinite(value)
                if scalar and key not in ("seed", "step", "epoch"):
                    self.writer.add_scalar(f"{tag}/{record['kind']}_{key}", value, step)

    def discard(self, seed: int, column: str) -> None:
        """Drop the records of one (seed, column) stage, before it is run again."""
        kept = [r for r in self.records if (r.get("seed"), r.get("column")) != (seed, column)]
        if len(kept) != len(self.records):
            self.records = kept
            write_text(self._jsonl, "".join(jsonio.dumps(r) + "\n" for r in kept))

    def flush(self) -> None:
        """Rewrite ``metrics.csv`` (evaluations) and flush TensorBoard."""
        rows = [r for r in self.records if r.get("kind", "eval") == "eval"]
        keys = sorted({k for r in rows for k in r})
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)
        write_text(self.run_dir / "metrics.csv", buffer.getvalue())
        if self.writer is not None:
            self.writer.flush()

    def close(self) -> None:
        self.flush()
        if self.writer is not None:
            self.writer.close()


def _read_records(path: Path) -> list[dict[str, Any]]:
    """The records of ``path``; a last line that a killed run left unfinished (no newline at
    the end of the file) is dropped and the file rewritten without it."""
    if not path.exists():
        return []
    text = path.read_text(encoding="utf-8")
    lines = text.split("\n")
    complete, partial = lines[:-1], lines[-1]  # partial: "" when the file ends in a newline
    records = []
    for number, line in enumerate(complete, start=1):
        if not line.strip():
            continue
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            raise SuperbError(f"{path}: line {number} is not a JSON record") from None
    if partial:
        write_text(path, "".join(line + "\n" for line in complete if line.strip()))
    return records
