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

from superb.common.atomic import write_text

__all__ = ["MetricsLog"]

TENSORBOARD_KEYS = ("score", "success", "final_distance", "return", "loss")


@dataclass
class MetricsLog:
    run_dir: Path
    records: list[dict[str, Any]] = field(default_factory=list)
    writer: Any = None

    def __post_init__(self) -> None:
        path = self.run_dir / "metrics.jsonl"
        if path.exists():
            lines = [line for line in path.read_text(encoding="utf-8").splitlines() if line]
            self.records = [json.loads(line) for line in lines[:-1]]
            try:
                self.records += [json.loads(line) for line in lines[-1:]]
            except json.JSONDecodeError:  # a run killed while appending: drop its half line
                write_text(path, "".join(line + "\n" for line in lines[:-1]))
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
            handle.write(json.dumps(record, sort_keys=True) + "\n")
        if self.writer is not None:
            tag = f"seed{record['seed']}/{record['column']}"
            step = record.get("epoch", record.get("step", 0))
            for key in TENSORBOARD_KEYS:
                value = record.get(key)
                if isinstance(value, float) and math.isfinite(value):
                    self.writer.add_scalar(f"{tag}/{record['kind']}_{key}", value, step)

    def discard(self, seed: int, column: str) -> None:
        """Drop the records of one (seed, column) stage, before it is run again."""
        kept = [r for r in self.records if (r.get("seed"), r.get("column")) != (seed, column)]
        if len(kept) != len(self.records):
            self.records = kept
            write_text(self._jsonl, "".join(json.dumps(r, sort_keys=True) + "\n" for r in kept))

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
