"""Regenerate the bad command-line corpus: ``python tests/data/make_bad_cli_corpus.py``.

Every case is one ``superb`` command that must end in one line on stderr naming the file or
option and the problem, exit code 2, and no run directory. ``bad-cli/EXPECTED.json`` lists
them: ``args`` (``{bad}`` is this folder, ``{runs}`` a fresh runs folder, ``{copy}`` a fresh
copy of this folder, named ``copy`` in the working folder, for a case whose output would land
in it: the copy must be left as it was), ``env`` (variables to set, null: unset) when the
case needs them, and a piece of the message. The files are small inputs that are wrong in
exactly one way, or right (``run-finished``, ``d4rl-metadata.hdf5``) where the case's
problem is elsewhere.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np

BAD = Path(__file__).parent / "bad-cli"


def run(*args: str, runs: str = "{runs}") -> list[str]:
    return ["run", *args, "--runs-dir", runs, "--quiet"]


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


def small_rewarded(n: int = 12, seed: int = 0) -> dict[str, np.ndarray]:
    """Two episodes of ``n / 2`` steps with rewards: arrays of a valid small dataset."""
    rng = np.random.default_rng(seed)
    terminals = np.zeros(n, bool)
    terminals[[n // 2 - 1, n - 1]] = True
    return {
        "observations": rng.normal(size=(n, 2)).astype(np.float32),
        "actions": rng.uniform(-1, 1, size=(n, 2)).astype(np.float32),
        "rewards": rng.uniform(size=n).astype(np.float32),
        "terminals": terminals,
    }


def write_d4rl_with_metadata(path: Path) -> None:
    """A small D4RL file with rewards and D4RL's ``metadata/`` group (what a conversion onto
    itself used to drop)."""
    import h5py

    with h5py.File(path, "w") as handle:
        for key, value in small_rewarded().items():
            handle.create_dataset(key, data=value)
        handle.create_dataset("timeouts", data=np.zeros(12, bool))
        handle.create_dataset("metadata/algorithm", data="hand-made")


def write_finished_run(folder: Path) -> None:
    """A finished run as ``superb run`` leaves it (config.json, results.json, one seed's
    labels.npz) on 2,000 generated point-maze steps, with BC and SB(1) evaluated."""
    from superb.common import jsonio
    from superb.pipeline.config import get_preset
    from superb.pipeline.plan import RunPlan
    from superb.pipeline.rundir import save_run_config

    folder.mkdir()
    plan = RunPlan(
        dataset="pointmaze-medium-stitch-singletask",
        methods=("bc", "superb"),
        iterations=(1,),
        data_size=2000,
        eval_episodes=2,
    )
    save_run_config(folder, plan, get_preset("quick"))

    def evaluation(column: str, score: float) -> dict[str, object]:
        return {"column": column, "episodes": 2, "epoch": 10, "final_distance": 20.0,
                "length": 1000.0, "return": -1000.0, "score": score, "seed": 0,
                "start_target": None, "success": score / 100}  # fmt: skip

    records = {
        key: [
            {
                "best": evaluation(key, score),
                "column": key,
                "curve": [evaluation(key, score)],
                "last": evaluation(key, score),
                "seconds": 1.0,
                "seed": 0,
            }
        ]
        for key, score in (("bc", 0.0), ("sb1", 50.0))
    }
    statistics = {"mean": -300.0, "min": -333.0, "q05": -333.0, "median": -310.0,
                  "q95": -250.0, "max": -200.0}  # fmt: skip
    results = {
        "dataset": plan.dataset,
        "dataset_info": {"fingerprint": "0123456789abcdef"},
        "data_seed": 0,
        "score": "success",
        "evaluated": True,
        "columns": ["bc", "sb1"],
        "seeds": [0],
        "eval_episodes": 2,
        "eval_actions": "sample",
        "records": records,
        "label_statistics": {"0": [statistics, {**statistics, "mean": -290.0}]},
        "auto_iterations": {},
        "gamma": 0.997,
        "floor": -333.3,
        "wall_seconds": 10.0,
    }
    (folder / "results.json").write_text(jsonio.dumps(results, indent=1))
    (folder / "seed-0").mkdir()
    rng = np.random.default_rng(0)
    labels = rng.uniform(-333, -200, size=40)
    np.savez(
        folder / "seed-0" / "labels.npz",
        observations=rng.uniform(0, 20, size=(40, 2)).astype(np.float32),
        labels_0=labels,
        labels_1=labels + 1.0,
    )


def edited_run(source: Path, folder: Path, edit: Callable[[dict], None]) -> None:
    """A copy of the finished run whose results.json ``edit`` changed (by hand, as it were)."""
    shutil.copytree(source, folder)
    results = json.loads((folder / "results.json").read_text())
    edit(results)
    (folder / "results.json").write_text(json.dumps(results, indent=1))


def write_run_on_changed_data(folder: Path) -> None:
    """A run started on ``copy/data-now.npz`` (the test's copy of this folder, relative to its
    working folder) whose data.json records other data: the file was replaced since."""
    from superb.pipeline.config import get_preset
    from superb.pipeline.plan import RunPlan
    from superb.pipeline.rundir import bind_data, save_run_config

    folder.mkdir()
    plan = RunPlan(dataset="copy/data-now.npz", methods=("rvs",), iterations=(1,))
    save_run_config(folder, plan, get_preset("quick"))
    identity = {"dataset": plan.dataset, "generated": False, "data_size": None, "data_seed": 0,
                "fingerprint": "0123456789abcdef", "source": plan.dataset}  # fmt: skip
    bind_data(folder, identity)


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
    np.savez(BAD / "data-now.npz", **small_rewarded(seed=1))
    write_d4rl_with_metadata(BAD / "d4rl-metadata.hdf5")
    (BAD / "folder.hdf5").mkdir()  # a folder named as a file
    (BAD / "folder.hdf5" / "keep").write_text("a folder where a file is expected\n")
    write_finished_run(BAD / "run-finished")
    edited_run(
        BAD / "run-finished",
        BAD / "run-score-text",
        lambda r: r["records"]["sb1"][0]["last"].update(score="abc"),
    )
    edited_run(BAD / "run-finished", BAD / "run-records-list", lambda r: r.update(records=[]))
    shutil.copytree(BAD / "run-finished", BAD / "run-labels-cut")
    cut = BAD / "run-labels-cut" / "seed-0" / "labels.npz"
    cut.write_bytes(cut.read_bytes()[:300])
    write_run_on_changed_data(BAD / "run-data-changed")
    shutil.copytree(BAD / "run-data-changed", BAD / "run-data-record-cut")
    (BAD / "run-data-record-cut" / "data.json").write_text('{"dataset": "copy/da')
    sweep = 'datasets = ["pointmaze-medium-stitch-singletask"]\nmethods = "bc"\ndata_size = 2000\n'
    (BAD / "sweep-two.toml").write_text(sweep + "[settings.a]\n[settings.b]\n")
    (BAD / "sweep-missing.toml").write_text('datasets = ["./missing.npz"]\nmethods = "bc"\n')
    (BAD / "sweep-episodes.toml").write_text(sweep + "episodes = 1000000000\n")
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
            run("--dataset", "{bad}/data-now.npz", "--set", "qrn.time_limit=4"),
            "data-now.npz: field 'terminals': a trajectory runs 5 steps (rows 0-4), longer than "
            "qrn.time_limit=4: set it to the env's step limit, or qrn.time_limit=null",
        ),
        (
            ["augment", "{bad}/data-now.npz", "{runs}/out.npz", "--set", "qrn.time_limit=4"],
            "data-now.npz: field 'terminals': a trajectory runs 5 steps (rows 0-4)",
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
    finished = "{bad}/run-finished"
    not_folder = "{bad}/config-list.json: is a file, not a folder"
    cases += [
        # outputs: one rule for every command, before any work
        (["data", "convert", "{copy}/d4rl-metadata.hdf5", "{copy}/d4rl-metadata.hdf5"],
         "d4rl-metadata.hdf5: is the input; write to another path"),
        (["data", "convert", "{bad}/no-rewards.npz", "{copy}/d4rl-metadata.hdf5"],
         "d4rl-metadata.hdf5: a file of that name exists; choose another output"),
        (["data", "convert", "{bad}/no-rewards.npz", "{copy}/folder.hdf5"],
         "folder.hdf5: a folder of that name exists"),
        (["data", "convert", "{bad}/no-rewards.npz", "{runs}/out.csv"],
         "out.csv: unknown extension '.csv'"),
        (["augment", "{copy}/data-now.npz", "{copy}/data-now.npz"], "data-now.npz: is the input"),
        (["augment", "{bad}/d4rl-metadata.hdf5", "{bad}/d4rl-metadata.hdf5/x.npz"],
         "d4rl-metadata.hdf5 is a file, not a folder"),
        (["augment", "{bad}/d4rl-metadata.hdf5", "{runs}/out.csv"],
         "out.csv: unknown extension '.csv' (expected .hdf5 or .h5 for D4RL, .npz for OGBench,"),
        (["evaluate", finished, "--out", "{runs}/rows.txt"],
         "--out {runs}/rows.txt: unknown extension '.txt' (expected .json)"),
        (["report", finished, "--out", "{bad}/config-list.json"], f"--out {not_folder}"),
        (["sweep", "{bad}/sweep-two.toml", "--out", "{bad}/config-list.json"],
         f"--out {not_folder}"),
        (run("--data-size", "2000", runs="{bad}/config-list.json"), f"--runs-dir {not_folder}"),
        (["data", "info", "pointmaze-medium-stitch", "--size", "2000"],
         "SUPERB_DATA={bad}/config-list.json: is a file, not a folder",
         {"SUPERB_DATA": "{bad}/config-list.json"}),
        (run("--data-size", "2000"),
         "HOME={bad}/config-list.json: not a folder, so the dataset cache ~/.cache/superb "
         "cannot be made", {"HOME": "{bad}/config-list.json", "SUPERB_DATA": None}),
        # sizes that cannot fit: refused with the estimate
        (run("--data-size", "1000000000000"),
         "--data-size 1,000,000,000,000: pointmaze-medium-stitch-singletask at this size needs "
         "about 320.0 TB of memory (1,000,000,000,000 transitions x ~320 bytes)"),
        (["data", "make", "pointmaze-medium-stitch", "--size", "1000000000000"],
         "--size 1,000,000,000,000: pointmaze-medium-stitch at this size needs about 320.0 TB"),
        (run("--data-size", "2000", "--episodes", "1000000000"),
         "--episodes 1,000,000,000: the episodes are evaluated at once, an env each, which "
         "needs about 3.0 PB of memory"),
        (["evaluate", finished, "--episodes", "1000000000"], "--episodes 1,000,000,000: the"),
        (run("--seeds", "99999999999999999999"),
         "--seeds '99999999999999999999' names 99,999,999,999,999,999,999 seeds; one run trains "
         "at most 10,000"),
        (small_maze_run("qrn.hidden=[100000000]"),
         "qrn.hidden=[100000000]: a network of this size needs about 614.4 GB of memory"),
        ([*small_maze_run("dt.context=100000"), "--methods", "dt"],
         "dt.context=100000: a network of this size needs about"),
        # the data a run started on
        (run("--resume", "{copy}/run-data-changed"),
         "copy/data-now.npz: field 'fingerprint': the data changed since"),
        (run("--resume", "{copy}/run-data-record-cut"), "data.json: not valid JSON"),
        # what report reads back
        (["report", "{bad}/run-score-text"],
         "run-score-text/results.json: field 'records.sb1[0].last.score': expected a number, "
         "got 'abc'"),
        (["report", "{bad}/run-records-list"],
         "run-records-list/results.json: field 'records': expected an object, got a list"),
        (["report", "{bad}/run-labels-cut"],
         "run-labels-cut/seed-0/labels.npz: field 'file': not a readable npz archive"),
        (["report", finished, finished], "run-finished: named twice"),
        (["report", finished, "--bootstrap-reps", "1000000000"],
         "--bootstrap-reps 1,000,000,000: must be 1..100,000"),
        # sweeps: a dry run fails where the run would; an empty selection is an error
        (["sweep", "{bad}/sweep-missing.toml", "--dry-run", "--out", "{runs}/sweep"],
         "./missing.npz: field 'file': no such file or folder"),
        (["sweep", "{bad}/sweep-episodes.toml", "--dry-run", "--out", "{runs}/sweep"],
         "--episodes 1,000,000,000: the episodes are evaluated at once"),
        (["sweep", "{bad}/sweep-two.toml", "--out", "{runs}/sweep", "--settings", ""],
         "--settings '' names no setting"),
        (["sweep", "{bad}/sweep-two.toml", "--out", "{runs}/sweep", "--datasets", ","],
         "--datasets ',' names no dataset"),
        (["evaluate", finished, "--columns", ""], "--columns '' names no column"),
        # found probing: odd values that ran for hours or named nothing
        (run("--dataset", ""), "--dataset '' names no dataset"),
        (run("--data-size", "2000"), "SUPERB_DATA is set but empty", {"SUPERB_DATA": ""}),
        (["augment", "{bad}/d4rl-metadata.hdf5", "{runs}/" + "a" * 245 + ".npz"],
         "is too long for its file system (267 bytes with the temporary name, at most 255)"),
        (["augment", "{bad}/d4rl-metadata.hdf5", "{runs}/x.npz", "--iterations", "100"],
         "--iterations must be a count in 1..99, got 100"),
        (["toy", "samples", "--seeds", "1", "--out", "{bad}/config-list.json"],
         f"--out {not_folder}"),
        (["data", "train-controller", "ant", "--out", "{bad}/config-list.json"],
         f"--out {not_folder}"),
        (["data", "export-behaviour", finished, "--to", "{bad}/config-list.json"],
         f"--to {not_folder}"),
        (["toy", "necessity", "--n", "100000000"], "--n must be at most 200, got 100,000,000"),
        (["toy", "samples", "--max-episodes", "1000000000000", "--out", "{runs}/samples"],
         "--max-episodes must be at most 65,536"),
        (["sweep", "{bad}/sweep-two.toml", "--out", "{bad}/sweep-two.toml"],
         "sweep-two.toml: is the input file; name a folder"),
        (["sweep", "{bad}/sweep-two.toml", "--out", "{runs}/sweep", "--bootstrap-reps", "1000001"],
         "--bootstrap-reps 1,000,001: must be 1..100,000"),
    ]  # fmt: skip
    expected = [
        {"args": case[0], "message": case[1], **({"env": case[2]} if len(case) > 2 else {})}
        for case in cases
    ]
    (BAD / "EXPECTED.json").write_text(json.dumps(expected, indent=1) + "\n")


if __name__ == "__main__":
    main()
