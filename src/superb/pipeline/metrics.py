"""The run's log of scalars: evaluations and training losses as JSONL, CSV, TensorBoard and
(``--logger wandb``) Weights & Biases.

Every record has a ``kind``: ``eval`` (one evaluation of a column's policy: score, success,
final distance, ...) or ``train`` (a training loss at a fixed interval: QRN epochs, policy
epochs, IQL chunks). ``metrics.jsonl`` is appended record by record; ``metrics.csv`` (the
evaluations only) is rewritten whole when a stage finishes. When a killed run resumes, the
records of the stage it restarts are dropped first, so no row appears twice.

The run directory is the source of truth; TensorBoard (when ``tensorboardX`` is installed)
and wandb get the same scalars (:func:`scalars`), wandb also the run's config. wandb runs in
offline mode unless ``WANDB_MODE`` says otherwise (nothing here reaches a server): its files
go to ``RUN_DIR/wandb/`` and ``wandb sync`` uploads them later.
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

__all__ = ["LOGGERS", "MetricsLog", "check_logger", "scalars"]

TENSORBOARD_KEYS = ("score", "success", "final_distance", "return")
LOGGERS = ("tensorboard", "wandb")


def scalars(record: dict[str, Any]) -> tuple[dict[str, float], int]:
    """The record's scalars as ``{tag: value}`` and its step: ``seed{S}/{column}/{kind}_{key}``
    for the evaluation keys of an ``eval`` record, every finite float of a ``train`` one."""
    kind = record.get("kind", "eval")
    tag = f"seed{record['seed']}/{record['column']}"
    step = int(record.get("epoch", record.get("step", 0)))
    keys = TENSORBOARD_KEYS if kind == "eval" else sorted(record)
    out = {}
    for key in keys:
        value = record.get(key)
        if (
            isinstance(value, float)
            and math.isfinite(value)
            and key not in ("seed", "step", "epoch")
        ):
            out[f"{tag}/{kind}_{key}"] = value
    return out, step


def check_logger(name: str) -> None:
    """A one-line error for an unknown logger, or for wandb when it is not installed."""
    if name not in LOGGERS:
        raise SuperbError(f"--logger: unknown logger '{name}' (choose from {', '.join(LOGGERS)})")
    if name == "wandb":
        try:
            import wandb  # noqa: F401
        except ImportError:
            raise SuperbError(
                "--logger wandb needs the 'wandb' package: pip install 'superb[wandb]'"
            ) from None


def _start_wandb(run_dir: Path, config: dict[str, Any] | None) -> Any:
    import os

    import wandb

    return wandb.init(
        project=os.environ.get("WANDB_PROJECT", "superb"),
        name=run_dir.name,
        dir=str(run_dir),
        config=config or {},
        mode=os.environ.get("WANDB_MODE", "offline"),
        resume="allow",
        id=run_dir.name.replace(".", "-")[-64:],
    )


@dataclass
class MetricsLog:
    run_dir: Path
    records: list[dict[str, Any]] = field(default_factory=list)
    writer: Any = None
    logger: str = "tensorboard"  # or "wandb": also Weights & Biases
    config: dict[str, Any] | None = None  # the run's config, for wandb
    wandb_run: Any = None

    def __post_init__(self) -> None:
        check_logger(self.logger)
        self.records = _read_records(self.run_dir / "metrics.jsonl")
        if self.logger == "wandb":
            self.wandb_run = _start_wandb(self.run_dir, self.config)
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
        values, step = scalars(record)
        if self.writer is not None:
            for tag, value in values.items():
                self.writer.add_scalar(tag, value, step)
        if self.wandb_run is not None and values:
            column = f"seed{record['seed']}/{record['column']}"
            self.wandb_run.log({**values, f"{column}/{record['kind']}_step": step})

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
        if self.wandb_run is not None:
            self.wandb_run.finish()
            self.wandb_run = None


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
