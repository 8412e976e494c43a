"""Regenerate the bad command-line corpus: ``python tests/data/make_bad_cli_corpus.py``.

Every case is one ``superb`` command that must end in one line on stderr naming the file or
option and the problem, exit code 2, and no run directory. ``bad-cli/EXPECTED.json`` lists
them: ``args`` (``{bad}`` is this folder, ``{runs}`` a fresh runs folder) and a piece of the
message. The files are small inputs that are wrong in exactly one way.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

BAD = Path(__file__).parent / "bad-cli"


def run(*args: str) -> list[str]:
    return ["run", *args, "--runs-dir", "{runs}", "--quiet"]


def small_maze_run(*settings: str) -> list[str]:
    """A run on 2,000 generated point-maze steps with ``--set S`` for each of ``settings``."""
    sets = [arg for setting in settings for arg in ("--set", setting)]
    return run("--dataset", "pointmaze-medium-stitch-singletask", "--data-size", "2000", *sets)


def write_run_dir(folder: Path, edit: bool) -> None:
    """A run directory whose config.json was (``edit``) changed after the run started."""
    from superb.pipeline.config import get_preset
    from superb.pipeline.plan import RunPlan
    from superb.pipeline.rundir import save_run_config

    folder.mkdir()
    save_run_config(
        folder, RunPlan(dataset="pointmaze-medium-stitch-singletask"), get_preset("quick")
    )
    if edit:
        payload = json.loads((folder / "config.json").read_text())
        payload["config"]["qrn"]["epochs"] = 9  # still a valid config
        (folder / "config.json").write_text(json.dumps(payload, indent=1))


def main() -> None:
    shutil.rmtree(BAD, ignore_errors=True)
    BAD.mkdir()
    files = {
        "config-list.json": b"[1, 2]",
        "config-number.json": b"3",
        "config-string.json": b'"qrn"',
        "config-latin1.json": b'{"qrn": {"epochs": 3}} ' + b'"caf\xe9"',
        "config-infinity.json": b'{"targets": {"delta": Infinity}}',
        "config-nan-floor.toml": b"[labels]\nfloor = nan\n",
        "config-dead-field.json": b'{"augment": {"iterations": 2}}',
        "config-section-not-table.json": b'{"qrn": 3}',
    }
    for name, content in files.items():
        (BAD / name).write_bytes(content)
    # a raw OGBench file: goal-conditioned, no rewards
    n = 12
    terminals = np.zeros(n, bool)
    terminals[[5, 11]] = True
    np.savez(
        BAD / "no-rewards.npz",
        observations=np.arange(2 * n, dtype=np.float32).reshape(n, 2),
        actions=np.zeros((n, 2), np.float32),
        terminals=terminals,
    )
    write_run_dir(BAD / "run-edited", edit=True)
    write_run_dir(BAD / "run-latin1", edit=False)
    (BAD / "run-latin1" / "config.json").write_bytes(b'{"plan": "caf\xe9"}')

    top = "the top level must be a table of sections"
    cases = [
        (run("--config", "{bad}/config-list.json"), f"config-list.json: {top}"),
        (run("--config", "{bad}/config-number.json"), f"config-number.json: {top}"),
        (run("--config", "{bad}/config-string.json"), f"config-string.json: {top}"),
        (run("--config", "{bad}/config-latin1.json"), "config-latin1.json: not UTF-8 text"),
        (run("--config", "{bad}/config-infinity.json"), "targets.delta: expected a finite number"),
        (run("--config", "{bad}/config-nan-floor.toml"), "labels.floor: expected a finite number"),
        (
            run("--config", "{bad}/config-dead-field.json"),
            "unknown config field 'augment.iterations'",
        ),
        (run("--config", "{bad}/config-section-not-table.json"), "qrn: expected a table of fields"),
        (run("--dataset", "{bad}/no-rewards.npz"), "field 'rewards': the file has none"),
        (run("--dataset", "{bad}/no-rewards.npz", "--data-size", "100"), "does not apply"),
        (run("--dataset", "./missing.hdf5"), "missing.hdf5: field 'file': no such file or folder"),
        (run("--dataset", "data/missing.npz"), "missing.npz: field 'file': no such file or folder"),
        (run("--resume", "{bad}/run-edited"), "field 'digest': the config was changed"),
        (run("--resume", "{bad}/run-latin1"), "config.json: not UTF-8 text"),
        (run("--resume", "{bad}/config-list.json"), "not a run directory"),
        (run("--resume", "{bad}/run-edited", "--episodes", "5"), "leave out --episodes"),
        (run("--iterations", "0"), "--iterations must be counts in 1..99"),
        (["report", "{bad}/config-list.json"], "a file, not a run directory"),
        (
            ["augment", "{bad}/no-rewards.npz", "{runs}/out.npz", "--seed", "-1"],
            "--seed and --data-seed must be >= 0",
        ),
        (run("--iterations", "100"), "--iterations must be counts in 1..99"),
        (run("--data-size", "0"), "--data-size must be a positive integer, got 0"),
        (run("--episodes", "0"), "--episodes must be an integer >= 1, got 0"),
        (run("--eval-every", "-3"), "--eval-every must be an integer >= 0"),
        (
            run("--set", "targets.delta=Infinity"),
            "targets.delta: expected a finite number, got inf",
        ),
        (run("--set", "labels.floor=NaN"), "labels.floor: expected a finite number, got nan"),
        (run("--seeds", "0"), "--seeds '0' names no seed"),
        (run("--seeds", "5:2"), "--seeds '5:2' names no seed"),
        (run("--methods", "superb-keep-originals"), "unknown method 'superb-keep-originals'"),
        (run("--iterations", "auto:0"), "--iterations auto:M needs M in 1..99, got 0"),
        (run("--iterations", "2,auto:x"), "'auto:M' needs an integer M"),
        (run("--set", "augment.auto_target=2"), "augment.auto_*: StoppingRule.target"),
        (
            small_maze_run("qrn.head=sigmoid", "labels.clip_targets=false"),
            "qrn.head=sigmoid: QRNConfig.head='sigmoid' needs the feasible return range",
        ),
        (
            small_maze_run("qrn.time_limit=200"),
            "qrn.time_limit=200: pointmaze-medium-stitch-singletask's episodes end at 1000 "
            "steps (its env's step limit); set qrn.time_limit=1000",
        ),
        (
            [*small_maze_run("targets.dt_rule=corl"), "--methods", "dt"],
            "targets.dt_rule=corl: CORL's DT target returns are for halfcheetah, hopper, "
            "walker2d; pointmaze-medium-stitch-singletask is none of them",
        ),
        (
            run(
                *("--dataset", "hopper-random", "--data-size", "2000", "--methods", "rvs,dt"),
                *("--set", "targets.dt_rule=corl", "--set", "labels.gamma=0.99"),
            ),
            "targets.dt_rule=corl: CORL's targets are undiscounted returns of the stored "
            "rewards, and this run's labels have gamma 0.99",
        ),
    ]
    expected = [{"args": args, "message": message} for args, message in cases]
    (BAD / "EXPECTED.json").write_text(json.dumps(expected, indent=1) + "\n")


if __name__ == "__main__":
    main()
