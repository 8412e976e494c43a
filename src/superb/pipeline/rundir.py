"""The run directory: its name, the resolved config it is bound to, and resume checks."""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from datetime import datetime
from pathlib import Path

from superb.common.atomic import write_text
from superb.common.jsonio import read_json
from superb.errors import SuperbError
from superb.pipeline.config import SuperbConfig, config_from_dict, config_to_dict
from superb.pipeline.plan import RunPlan

__all__ = [
    "config_digest",
    "dataset_folder_name",
    "load_run_config",
    "new_run_dir",
    "save_run_config",
]


def dataset_folder_name(dataset: str) -> str:
    """A dataset name or path as a folder name: its last part, odd characters as ``_``."""
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in Path(dataset).name)


def new_run_dir(root: Path, dataset: str) -> Path:
    """A fresh ``root/<timestamp>-<dataset>`` folder (suffixed when the name is taken)."""
    stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
    safe = dataset_folder_name(dataset)
    path = root / f"{stamp}-{safe}"
    suffix = 1
    while path.exists():
        suffix += 1
        path = root / f"{stamp}-{safe}-{suffix}"
    path.mkdir(parents=True)
    return path


def _payload(plan: RunPlan, config: SuperbConfig) -> dict[str, object]:
    return {"plan": asdict(plan), "config": config_to_dict(config)}


def _digest(payload: dict[str, object]) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode("utf-8")).hexdigest()


def config_digest(plan: RunPlan, config: SuperbConfig) -> str:
    """SHA-256 of the resolved plan and config as ``config.json`` holds them (canonical JSON
    of the config read back, so that e.g. an int in a float field digests as its float)."""
    return _digest(_payload(plan, config_from_dict(config_to_dict(config))))


def save_run_config(run_dir: Path, plan: RunPlan, config: SuperbConfig) -> None:
    """Write ``config.json``: the plan, the config and their digest (what --resume checks).
    The config is written as it reads back, so the digest covers exactly the file's text."""
    payload = _payload(plan, config_from_dict(config_to_dict(config)))
    payload["digest"] = _digest(payload)
    write_text(run_dir / "config.json", json.dumps(payload, indent=1, sort_keys=True))


def load_run_config(run_dir: Path) -> tuple[RunPlan, SuperbConfig]:
    """The plan and config a run directory was started with.

    Refuses a ``config.json`` edited after the run began (its digest no longer matches):
    finished stages were computed with the old settings, and resuming would mix the two.
    The digest covers the file's own fields, so a run written by an older version, whose
    config lacks fields added since, still loads: a new field's default is the behaviour the
    older version had (the rule for adding config fields).
    """
    path = run_dir / "config.json"
    if not run_dir.is_dir():
        raise SuperbError(f"{run_dir}: not a run directory (--resume takes a run's folder)")
    payload = read_json(path, "not a run directory")
    try:
        if not isinstance(payload, dict):
            raise TypeError("the top level is not an object")
        plan_fields = dict(payload["plan"])
        for key in ("methods", "iterations", "seeds"):
            plan_fields[key] = tuple(plan_fields[key])
        plan, config = RunPlan(**plan_fields), config_from_dict(payload["config"])
    except SuperbError as error:
        raise SuperbError(f"{path}: {error}") from None
    except (KeyError, TypeError, ValueError) as error:
        raise SuperbError(f"{path}: not a valid run config ({error})") from None
    stored = payload.get("digest")
    as_written = _digest({"plan": payload["plan"], "config": payload["config"]})
    if stored not in (as_written, config_digest(plan, config)):
        raise SuperbError(
            f"{path}: field 'digest': the config was changed after the run started (or has no "
            "digest); finished stages used the old settings: start a new run instead"
        )
    return plan, config
