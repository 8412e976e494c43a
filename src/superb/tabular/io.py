"""Read tabular datasets: rows ``(episode, state, action, reward)`` from CSV or JSON.

CSV (UTF-8, with or without Excel's byte-order mark): a header line naming the columns (any
order, extra columns ignored, none named twice). JSON: a list of objects with those keys, or
``{"rows": [...]}``. Rows of one episode are contiguous and in time order; its last row ends
in a terminal state. States and actions are any labels.
"""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

from superb.errors import DataError
from superb.tabular.core import TabularDataset

__all__ = ["COLUMNS", "read_tabular"]

COLUMNS = ("episode", "state", "action", "reward")


def _rows_from_csv(text: str) -> list[dict[str, object]]:
    reader = csv.DictReader(text.splitlines())
    if reader.fieldnames is None:
        raise DataError("rows", "the file is empty")
    fields = [f.strip() for f in reader.fieldnames]
    first: dict[str, int] = {}
    for i, name in enumerate(fields):
        if name and name in first:  # DictReader would keep the last one without a word
            raise DataError(
                name, f"the header names this column twice (columns {first[name] + 1} and {i + 1})"
            )
        first.setdefault(name, i)
    for column in COLUMNS:
        if column not in fields:
            raise DataError(column, f"missing column (the header has: {', '.join(fields)})")
    return [{k.strip(): v for k, v in row.items() if k is not None} for row in reader]


def _rows_from_json(text: str) -> list[dict[str, object]]:
    try:
        payload = json.loads(text)
    except json.JSONDecodeError as error:
        raise DataError("rows", f"not valid JSON ({error.msg} at line {error.lineno})") from None
    if isinstance(payload, dict):
        payload = payload.get("rows")
    if not isinstance(payload, list):
        raise DataError("rows", 'expected a list of row objects or {"rows": [...]}')
    for i, row in enumerate(payload):
        if not isinstance(row, dict):
            raise DataError("rows", f"row {i} is not an object")
    return payload


def read_tabular(path: str | os.PathLike[str]) -> TabularDataset:
    """Read and validate a tabular dataset; errors name the file, the field and the row."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as error:
        raise DataError("file", f"cannot read: {error.strerror or error}", str(path)) from None
    try:
        text = raw.decode("utf-8-sig")  # Excel writes a byte-order mark first
    except UnicodeDecodeError as error:
        byte = raw[error.start : error.start + 1].hex()
        line = raw.count(b"\n", 0, error.start) + 1
        raise DataError(
            "file",
            f"not UTF-8 text (byte 0x{byte} on line {line}); save it as UTF-8",
            str(path),
        ) from None
    try:
        if not text.strip():
            raise DataError("rows", "the file is empty")
        is_json = path.suffix.lower() == ".json" or text.lstrip()[:1] in "[{"
        rows = _rows_from_json(text) if is_json else _rows_from_csv(text)
        if not rows:
            raise DataError("rows", "the file has no rows")
        columns: dict[str, list[object]] = {c: [] for c in COLUMNS}
        for i, row in enumerate(rows):
            for column in COLUMNS:
                value = row.get(column)
                if value is None or (isinstance(value, str) and not value.strip()):
                    raise DataError(column, f"row {i}: missing value")
                columns[column].append(value)
            columns["reward"][-1] = _number(columns["reward"][-1], i)
        return TabularDataset.from_rows(
            columns["episode"], columns["state"], columns["action"], columns["reward"]
        )
    except DataError as error:
        raise error.with_source(str(path)) from None


def _number(value: object, row: int) -> float:
    if isinstance(value, bool):
        raise DataError("reward", f"row {row}: {value!r} is not a number")
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise DataError("reward", f"row {row}: {value!r} is not a number") from None
    if not math.isfinite(number):
        raise DataError("reward", f"row {row}: {value!r} is not finite")
    return number
