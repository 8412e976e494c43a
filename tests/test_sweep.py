"""`superb sweep`: the spec and its trials, a 2 x 2 sweep on local Ray checked against plain
`superb run`, a killed sweep resumed, and the in-process fallback without Ray."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from superb.errors import SuperbError
from superb.sweeps.spec import spec_from_fields
from tests.conftest import (
    TINY_SETTINGS,
    invoke,
    load_script,
    tiny_overrides,
    trial_of_an_older_run,
)

DATASETS = ["pointmaze-medium-stitch-singletask", "pointmaze-medium-stitch-singletask-task2"]
TINY_SPEC = f"""
datasets = {json.dumps(DATASETS)}
methods = "bc,rvs,superb"
iterations = "1"
seeds = [0, 1]
data_size = 2000
episodes = 2
set = {json.dumps(list(TINY_SETTINGS))}
"""


def comparable(results: dict) -> dict:
    """A run's records and labels without wall times."""
    records = {
        column: [{k: v for k, v in r.items() if k != "seconds"} for r in column_records]
        for column, column_records in results["records"].items()
    }
    return {"records": records, "labels": results["label_statistics"]}


def read(path: Path) -> dict:
    return json.loads(path.read_text())


@pytest.fixture(scope="module")
def data_home(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("data")


@pytest.fixture
def env_data(data_home: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv("SUPERB_DATA", str(data_home))
    return data_home


def write_spec(folder: Path, text: str = TINY_SPEC) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "tiny.toml"
    path.write_text(text)
    return path


# ---------------------------------------------------------------------------- the spec
def test_spec_expands_every_trial_with_each_settings_options(tmp_path: Path) -> None:
    fields = {
        "datasets": [
            "pointmaze-medium-stitch-singletask",
            "pointmaze-large-stitch-singletask-task2",
        ],
        "methods": ["bc", "superb"],
        "iterations": [1, 2],
        "data_seeds": "3:5",
        "seeds": 2,
        "set": ["qrn.epochs=2"],
        "settings": {"base": {}, "min": {"set": ["augment.aggregate=min"], "seeds": [7]}},
    }
    # expanding a spec generates nothing: only the trials' options are checked
    spec = spec_from_fields(fields, tmp_path / "s.toml", tmp_path / "out")
    keys = [t.key for t in spec.trials]
    expected = [
        f"{s}/{d}/data{ds}-seed{seed}"
        for seed in (0, 1, 7)
        for s in ("base", "min")
        if (seed == 7) == (s == "min")
        for d in ("pointmaze-medium-stitch-singletask", "pointmaze-large-stitch-singletask-task2")
        for ds in (3, 4)
    ]
    assert keys == expected  # training seeds outermost, then settings, datasets, data seeds
    base = spec.trials[0]
    assert base.options.methods == "bc,superb" and base.options.iterations == "1,2"
    assert base.options.overrides == ("qrn.epochs=2",)
    minimum = next(t for t in spec.trials if t.setting == "min")
    assert minimum.options.overrides == ("qrn.epochs=2", "augment.aggregate=min")
    folder = tmp_path / "out/runs/min/pointmaze-medium-stitch-singletask/data3-seed7"
    assert minimum.run_dir == folder.resolve()
    assert [t.options.data_seed for t in spec.trials[:4]] == [3, 4, 3, 4]


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"datasets": ["x"], "epochs": 3}, "field 'epochs': unknown"),
        ({}, "field 'datasets': must be a non-empty list"),
        ({"datasets": ["x"], "resources": {"cpu": 0}}, "field 'resources.cpu': must be positive"),
        ({"datasets": ["x"], "resources": {"cpus": 1}}, "field 'resources.cpus': unknown"),
        ({"datasets": ["x"], "resources": {"pin_cores": 1}}, "'resources.pin_cores': must be true"),
        (
            {"datasets": ["x"], "resources": {"max_concurrent": 0}},
            "'resources.max_concurrent': must be a positive integer, got 0",
        ),
        ({"datasets": ["x"], "seeds": [1, -1]}, "field 'seeds': must be distinct integers"),
        ({"datasets": ["x"], "data_seeds": "5:2"}, "field 'data_seeds': '5:2' names no seed"),
        (
            {"datasets": ["x"], "settings": {"m": {"set": "augment.aggregate=min"}}},
            "field 'settings.m.set': must be a list of strings",
        ),
        ({"datasets": ["x"], "settings": {"a/b": {}}}, "field 'settings.a/b': not usable"),
        (
            {"datasets": ["x"], "methods": "bc,nope"},
            "setting 'default', dataset 'x': unknown method 'nope'",
        ),
        (
            {"datasets": ["x"], "set": ["qrn.nope=1"]},
            "setting 'default', dataset 'x': ",
        ),
        ({"datasets": ["p/x.npz", "q/x.npz"]}, "would share the run directory"),
        ({"datasets": ["x", "y", "x"]}, "field 'datasets': 'x' is listed twice"),
        ({"datasets": ["."]}, "field 'datasets': '.' names no dataset"),
        ({"datasets": ["d/x.hdf5"], "data_seeds": [0, 1]}, "'data_seeds': 'd/x.hdf5' is not gen"),
        ({"datasets": ["d/x.hdf5"], "data_size": 1000}, "'data_size': 'd/x.hdf5' is not gen"),
        ({"datasets": ["x"], "set": "a=1", "settings": {"m": {}}}, "field 'set': must be a list"),
        ({"datasets": ["x"], "settings": {1: {}}}, "setting names must be text, got 1"),
    ],
)
def test_bad_spec_fields_name_the_file_and_the_field(
    tmp_path: Path, fields: dict, message: str
) -> None:
    with pytest.raises(SuperbError) as info:
        spec_from_fields(fields, Path("sweep.toml"), tmp_path)
    assert str(info.value).startswith("sweep.toml: ")
    assert message in str(info.value)


def test_only_keeps_the_named_settings(tmp_path: Path) -> None:
    fields = {"datasets": ["x"], "settings": {"a": {}, "b": {"seeds": [1, 2]}, "c": {}}}  # a path
    spec = spec_from_fields(fields, Path("s.toml"), tmp_path).only(["c", "b"])
    assert spec.settings == ("b", "c")  # in the spec's order
    assert [t.key for t in spec.trials] == ["c/x/data0-seed0", "b/x/data0-seed1", "b/x/data0-seed2"]
    with pytest.raises(SuperbError, match=r"s\.toml: field 'settings': no setting 'd'"):
        spec.only(["d"])


def test_only_keeps_the_named_datasets_and_seeds(tmp_path: Path) -> None:
    fields = {"datasets": ["x", "y"], "seeds": [0, 1, 2], "settings": {"a": {}, "b": {}}}
    spec = spec_from_fields(fields, Path("s.toml"), tmp_path)
    kept = spec.only(datasets=["y"], seeds=[2, 0])
    keys = sorted(t.key for t in kept.trials)
    assert keys == sorted(f"{s}/y/data0-seed{n}" for s in "ab" for n in (0, 2))
    assert [t.key for t in kept.trials] == [t.key for t in spec.trials if t.key in keys]
    assert kept.settings == ("a", "b")
    both = spec.only(["b"], datasets=["x"])
    assert [t.key for t in both.trials] == [f"b/x/data0-seed{n}" for n in range(3)]
    with pytest.raises(
        SuperbError, match=r"s\.toml: field 'datasets': no dataset 'z' \(the spec has x, y\)"
    ):
        spec.only(datasets=["z"])
    with pytest.raises(
        SuperbError, match=r"s\.toml: field 'seeds': no seed '3' \(the spec has 0, 1, 2\)"
    ):
        spec.only(seeds=[3])


ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    ("name", "trials"),
    [
        ("antmaze", 2 * 2 + 1 + 2),
        ("antmaze-table1", 3 * 3),
        ("antmaze-baselines", 3),
        ("gym-table1", 6 * 3),
        ("gym-baselines", 3),
        ("gym-time-dt", 3),
        ("pointmaze-table1", 3),
        ("heldout", 9 * 3 * 3),
        ("iterations", 10 * 3 + 10 * 1),
        ("screen", None),
        ("study", None),
    ],
)
def test_the_projects_own_study_specs_expand(tmp_path: Path, name: str, trials: int | None) -> None:
    from superb.sweeps.spec import load_spec

    path = ROOT / "experiments" / f"{name}.toml"
    spec = load_spec(path, tmp_path)
    headers = path.read_text().count("\n[settings.")
    assert len(spec.settings) == max(1, headers)
    if trials is not None:
        assert len(spec.trials) == trials


# ---------------------------------------------------------------------------- on Ray
@pytest.fixture(scope="module")
def ray_sweep(tmp_path_factory: pytest.TempPathFactory, data_home: Path) -> tuple[Path, str]:
    """The 2 x 2 tiny sweep on local Ray, run once (in a subprocess, as a user runs it)."""
    pytest.importorskip("ray")
    folder = tmp_path_factory.mktemp("ray")
    spec = write_spec(folder)
    env = {**os.environ, "SUPERB_DATA": str(data_home)}
    command = [sys.executable, "-m", "superb.cli", "sweep", str(spec), "--quiet"]
    done = subprocess.run(
        [*command, "--out", str(folder / "out"), "--bootstrap-reps", "200"],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return folder / "out", done.stdout


def test_ray_sweep_writes_a_run_directory_per_trial_equal_to_superb_run(
    ray_sweep: tuple[Path, str],
    env_data: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    out, stdout = ray_sweep
    runs = sorted(out.glob("runs/default/*/data0-seed*"))
    assert [f"{r.parent.name}/{r.name}" for r in runs] == [
        f"{d}/data0-seed{s}" for d in sorted(DATASETS) for s in (0, 1)
    ]
    for run_dir in runs:
        for name in (
            "config.json",
            "results.json",
            "seed-{}/labels.npz",
            "seed-{}/policy-sb1.msgpack",
        ):
            assert (run_dir / name.format(run_dir.name[-1])).is_file(), (run_dir, name)
    # the oracle: the same trial as a plain `superb run` in this process
    trial = out / "runs/default/pointmaze-medium-stitch-singletask-task2/data0-seed1"
    invoke(
        [
            "run", "--dataset", DATASETS[1], "--methods", "bc,rvs,superb", "--iterations", "1",
            "--seeds", "1:2", "--data-size", "2000", "--episodes", "2",
            "--runs-dir", str(tmp_path / "runs"), "--quiet", *tiny_overrides(),
        ],
        capsys,
    )  # fmt: skip
    (plain,) = (tmp_path / "runs").iterdir()
    assert comparable(read(trial / "results.json")) == comparable(read(plain / "results.json"))
    # the rows: one per trial, the last score of each column as its run directory records it
    rows = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
    assert len(rows) == 4
    for row in rows:
        assert row["run_dir"] == f"runs/{row['key']}"  # relative: the sweep folder can move
        results = read(out / row["run_dir"] / "results.json")
        assert row["scores"] == {c: r[0]["last"]["score"] for c, r in results["records"].items()}
    (invocation,) = read(out / "sweep.json")["invocations"]
    assert invocation["engine"] == "ray" and invocation["trials_run"] == 4
    assert stdout.count("] default/") == 4  # one progress line per finished trial
    summary = (out / "summary.md").read_text()
    assert "# Sweep tiny.toml: 4 of 4 trials finished" in summary
    for dataset in DATASETS:
        assert f"| {dataset} (2 seeds) " in summary  # each dataset's two trials pooled
    assert "Aggregate over 2 datasets x 2 seeds" in summary and "IQM" in summary
    assert (out / "plots/default-aggregate.png").stat().st_size > 1000
    # `superb report` works on a trial's run directory as on any run
    report = invoke(["report", str(trial), "--bootstrap-reps", "50"], capsys)
    assert DATASETS[1] in report


def session_pids(session: int) -> list[int]:
    """The live processes of a session (fields 3 and 6 of /proc/PID/stat: state and session,
    read after the command name); a zombie has ended and waits for its parent."""
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):  # ended meanwhile
            continue
        if int(fields[3]) == session and fields[0] != "Z":
            pids.append(int(stat.parent.name))
    return pids


def kill_session(session: int) -> None:
    """SIGKILL to every process of a session, as a machine going down would do. Ray's workers
    run in process groups of their own, so a kill of the driver's group leaves them running:
    on CI they finished the trials they had just started before noticing their raylet had
    gone, and no trial was left to resume."""
    deadline = time.monotonic() + 30
    while (pids := session_pids(session)) and time.monotonic() < deadline:
        for pid in pids:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        time.sleep(0.05)
    assert not session_pids(session), "processes of the killed sweep are still running"


def test_killed_ray_sweep_resumes_with_the_same_command(
    ray_sweep: tuple[Path, str], data_home: Path, tmp_path: Path
) -> None:
    # at most 2 trials at once, so that a kill after the first finishes leaves trials to do on
    # a machine with 4 or more cores too (4 trials side by side finish within the same second)
    spec = write_spec(tmp_path, TINY_SPEC + "[resources]\nmax_concurrent = 2\n")
    out = tmp_path / "out"
    env = {**os.environ, "SUPERB_DATA": str(data_home)}
    command = [sys.executable, "-m", "superb.cli", "sweep", str(spec), "--quiet"]
    command += ["--out", str(out), "--bootstrap-reps", "50"]
    process = subprocess.Popen(
        command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True,
    )  # fmt: skip
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and process.poll() is None:
        if list(out.glob("runs/*/*/*/results.json")):
            break
        time.sleep(0.1)
    assert process.poll() is None, "the sweep ended before it could be killed"
    kill_session(process.pid)  # the driver, Ray's raylet and its workers, all at once
    process.wait()
    assert 1 <= len(list(out.glob("runs/*/*/*/results.json"))) < 4
    resumed = subprocess.run(command, env=env, capture_output=True, text=True, timeout=600)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    counts = re.search(r"4 trials: (\d) finished, (\d) to resume, (\d) new", resumed.stdout)
    assert counts is not None, resumed.stdout
    finished, to_resume, new = map(int, counts.groups())
    assert finished >= 1 and finished + to_resume + new == 4  # killed mid-trial: resumes
    assert resumed.stdout.count("] default/") == 4 - finished  # only the rest ran
    uninterrupted, _ = ray_sweep
    for run_dir in sorted(out.glob("runs/default/*/*")):
        same = uninterrupted / run_dir.relative_to(out)
        assert comparable(read(run_dir / "results.json")) == comparable(read(same / "results.json"))


# ---------------------------------------------------------------------------- without Ray
ONE_DATASET = TINY_SPEC.replace(json.dumps(DATASETS), json.dumps(DATASETS[:1]))


@pytest.fixture
def no_ray(monkeypatch: pytest.MonkeyPatch) -> None:
    """superb sweep as it runs where Ray is not installed."""
    import superb.sweeps.sweep as sweep

    monkeypatch.setattr(sweep, "ray_available", lambda: False)


def test_without_ray_the_trials_run_here_and_an_edited_spec_is_refused(
    env_data: Path, no_ray: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    one = ONE_DATASET
    spec = write_spec(tmp_path, one)
    out = tmp_path / "out"
    args = ["sweep", str(spec), "--out", str(out), "--quiet", "--bootstrap-reps", "20"]
    printed = invoke([*args, "--max-trials", "1"], capsys)
    assert "2 trials: 0 finished, 0 to resume, 2 new; running 1 (--max-trials)" in printed
    assert "Ray is not installed" in printed and "one after another" in printed
    (invocation,) = read(out / "sweep.json")["invocations"]
    assert invocation["engine"] == "serial" and invocation["trials_run"] == 1
    runs = out / "runs/default" / DATASETS[0]
    assert (runs / "data0-seed0/results.json").is_file() and not (runs / "data0-seed1").exists()
    only_seed0 = invoke([*args, "--seeds", "0:1", "--datasets", DATASETS[0]], capsys)
    assert "1 trials: 1 finished, 0 to resume, 0 new" in only_seed0
    assert not (runs / "data0-seed1").exists()
    again = invoke(args, capsys)
    assert "2 trials: 1 finished, 0 to resume, 1 new" in again
    assert (runs / "data0-seed1/results.json").is_file()
    assert invoke(args, capsys).count("] default/") == 0  # all finished: nothing runs
    (out / "summary.md").unlink()
    only_summary = invoke([*args, "--max-trials", "0"], capsys)
    assert "running 0 (--max-trials)" in only_summary and (out / "summary.md").is_file()
    assert len(read(out / "sweep.json")["invocations"]) == 2
    import shutil

    shutil.rmtree(runs / "data0-seed1")  # as the edited-spec message suggests
    invoke([*args, "--max-trials", "0"], capsys)
    rows = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
    assert [row["key"] for row in rows] == [f"default/{DATASETS[0]}/data0-seed0"]
    assert "1 of 2 trials finished" in (out / "summary.md").read_text()
    again = invoke([*args, "--seeds", "1:2"], capsys)  # and the removed trial runs again
    assert "1 trials: 0 finished, 0 to resume, 1 new" in again
    assert (runs / "data0-seed1/results.json").is_file()

    from superb.cli import main

    spec.write_text(one.replace("episodes = 2", "episodes = 3"))
    with pytest.raises(SystemExit) as info:
        main(["sweep", str(spec), "--out", str(out), "--quiet"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "config.json: field 'digest'" in err and "started with other settings" in err
    with pytest.raises(SystemExit):
        main(["sweep", str(spec), "--out", str(out), "--engine", "ray"])
    assert "Ray is not installed" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["sweep", str(spec), "--out", str(out), "--settings", "nope"])
    assert "no setting 'nope' (the spec has default)" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["sweep", str(spec), "--out", str(out), "--dry-run", "--datasets", "nope"])
    assert f"no dataset 'nope' (the spec has {DATASETS[0]})" in capsys.readouterr().err


def test_a_failed_trial_is_reported_and_does_not_stop_the_others(
    env_data: Path, no_ray: None, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from superb.cli import main

    # a bounded return-model head needs clipped labels: refused when the run starts
    text = ONE_DATASET.replace("seeds = [0, 1]", "seeds = [0]")
    text += (
        '[settings.bad]\nset = ["qrn.head=bounded", "labels.clip_targets=false"]\n[settings.good]\n'
    )
    spec = write_spec(tmp_path, text)
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as info:
        main(["sweep", str(spec), "--out", str(out), "--quiet", "--bootstrap-reps", "20"])
    assert info.value.code == 2
    printed, err = capsys.readouterr()
    assert "bad/" in printed and "FAILED: qrn.head=bounded" in printed
    assert "1 of 2 trials failed" in err
    assert (out / "runs/good" / DATASETS[0] / "data0-seed0/results.json").is_file()
    rows = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
    assert [("error" in r, r["setting"]) for r in rows] == [(True, "bad"), (False, "good")]
    assert (
        "| bad/" in (out / "summary.md").read_text()
        and "failed: qrn.head" in (out / "summary.md").read_text()
    )


PIN = """
import json, os, sys
from pathlib import Path
from superb.sweeps.sweep import pin_to_free_cores
cores = pin_to_free_cores(int(sys.argv[1]), Path(sys.argv[2]))
print(json.dumps({"given": cores, "bound": sorted(os.sched_getaffinity(0))}), flush=True)
sys.stdin.read()  # hold the cores until the test closes stdin
"""


def test_each_worker_gets_cores_no_other_worker_holds(tmp_path: Path) -> None:
    available = sorted(os.sched_getaffinity(0))
    width = max(1, len(available) // 2)
    slots = len(available) // width
    holders = [
        subprocess.Popen(
            [sys.executable, "-c", PIN, str(width), str(tmp_path)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        for _ in range(slots + 1)
    ]
    try:
        lines = [h.stdout.readline() for h in holders]  # type: ignore[union-attr]
    finally:
        for holder in holders:
            holder.communicate("", timeout=60)
    reports = [json.loads(line) for line in lines]
    given = [r["given"] for r in reports if r["given"] is not None]
    assert len(given) == slots and len(reports) - len(given) == 1  # one process too many
    assert sorted(c for cores in given for c in cores) == available[: slots * width]
    for report in reports:  # bound to exactly the cores given, or (none given) to them all
        assert report["bound"] == (report["given"] or available)
    # the slots are free again once their holders have exited
    again = subprocess.run(
        [sys.executable, "-c", PIN, str(width), str(tmp_path)],
        input="",
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert json.loads(again.stdout)["given"] == available[:width]


def test_summary_pools_each_datasets_trials_and_aggregates_the_complete_ones(
    tmp_path: Path,
) -> None:
    from superb.sweeps.sweep import trial_row, write_summary

    fields = {"datasets": ["a-maze", "b-maze"], "methods": "bc", "seeds": [0, 1]}
    spec = spec_from_fields(fields, tmp_path / "s.toml", tmp_path / "out")
    scores = {"a-maze": [20.0, 60.0], "b-maze": [90.0]}  # b-maze's second trial has not run
    rows = {}
    for trial in spec.trials:
        if trial.seed >= len(scores[trial.options.dataset]):
            continue
        score = scores[trial.options.dataset][trial.seed]
        last = {"score": score, "final_distance": 1.5}
        results = {
            "dataset": trial.options.dataset, "columns": ["bc"], "seeds": [trial.seed],
            "records": {"bc": [{"last": last, "best": last}]}, "score": "success",
            "eval_episodes": 20, "wall_seconds": 7.0, "label_statistics": {},
        }  # fmt: skip
        trial.run_dir.mkdir(parents=True)
        (trial.run_dir / "results.json").write_text(json.dumps(results))
        rows[trial.key] = trial_row(trial, results)
    text = write_summary(spec, tmp_path / "out", rows, reps=50)
    assert "# Sweep s.toml: 3 of 4 trials finished" in text
    assert "| a-maze (2 seeds) | 40.0 ± 20.0 (40.0) |" in text  # the two trials pooled
    assert "| b-maze (1 seed)  | 90.0 ± 0.0 (90.0)  |" in text
    assert "Aggregate over 1 dataset x 2 seeds" in text
    assert "| BC     | 40.0 [20.0, 60.0] |" in text  # the mean of a-maze's two runs
    assert "leaves out the datasets with fewer than 2 finished runs: b-maze (1)." in text
    assert "| default/b-maze/data0-seed1 | not run |" in text


def test_ray_resources_fit_the_machine_and_cpu_trials_keep_off_the_gpu(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    from superb.sweeps.spec import Resources
    from superb.sweeps.sweep import _concurrency, ray_env

    assert _concurrency(Resources(cpu=1), {"CPU": 16.0, "GPU": 1.0}, local=True) == 16
    assert _concurrency(Resources(cpu=2, gpu=0.5), {"CPU": 16.0, "GPU": 1.0}, local=True) == 2
    with pytest.raises(SuperbError, match=r"s\.toml: field 'resources': a trial asks for 4 CPU"):
        _concurrency(Resources(cpu=4), {"CPU": 2.0}, local=True, where="s.toml")
    with pytest.raises(SuperbError, match="asks for 1 CPU and 1 GPU"):
        _concurrency(Resources(cpu=1, gpu=1), {"CPU": 2.0}, local=True)
    assert _concurrency(Resources(cpu=4), {"CPU": 2.0}, local=False) == 1  # a cluster may grow
    assert _concurrency(Resources(max_concurrent=3), {"CPU": 16.0}, local=True) == 3
    assert _concurrency(Resources(max_concurrent=3), {"CPU": 2.0}, local=True) == 2
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("SUPERB_DATA", "data")
    monkeypatch.delenv("JAX_PLATFORMS", raising=False)
    env = ray_env(Resources())
    assert env["SUPERB_DATA"] == str(tmp_path / "data") and env["JAX_PLATFORMS"] == "cpu"
    assert "JAX_PLATFORMS" not in ray_env(Resources(gpu=1))
    assert ray_env(Resources(gpu=0.5))["XLA_PYTHON_CLIENT_PREALLOCATE"] == "false"
    assert ray_env(Resources(cpu=2, pin_cores=True))["OMP_NUM_THREADS"] == "2"


def test_a_trial_started_by_an_older_version_resumes_and_a_changed_spec_does_not(
    tmp_path: Path,
) -> None:
    """The trial's run directory holds a real ``config.json`` written before the dt, cql and
    policy.normalize_inputs fields existed (quick with top-5 proposals): the same settings
    today are that trial, partly run; other settings are an edit."""
    from superb.sweeps.sweep import trial_status

    for top_k, status in ((5, "partial"), (4, "edited")):
        trial = trial_of_an_older_run(tmp_path, top_k)
        assert trial_status(trial) == status


def test_a_trial_without_a_column_does_not_depend_on_that_columns_settings(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A new CQL (or DT, IQL) default changes what a run with that column computes, and
    nothing of a run without it: the AntMaze trials (rvs and SB(n), no cql) stay partial when
    the quick preset's CQL changes, a run with a cql column becomes an edit."""
    import dataclasses

    from superb.pipeline import config as config_module
    from superb.pipeline.rundir import save_run_config
    from superb.sweeps.spec import spec_from_fields
    from superb.sweeps.sweep import trial_status

    trial = trial_of_an_older_run(tmp_path)
    fields = {"datasets": ["antmaze-medium-diverse"], "methods": "rvs,cql", "seeds": [0]}
    (with_cql,) = spec_from_fields(fields, tmp_path / "c.toml", tmp_path / "c").trials
    from superb.pipeline.job import make_job

    with_cql.run_dir.mkdir(parents=True)
    save_run_config(with_cql.run_dir, *make_job(with_cql.options))
    assert (trial_status(trial), trial_status(with_cql)) == ("partial", "partial")

    original = config_module.cql_preset

    def changed(name: str):
        return dataclasses.replace(original(name), steps=12_345)

    monkeypatch.setattr(config_module, "cql_preset", changed)
    assert (trial_status(trial), trial_status(with_cql)) == ("partial", "edited")


@pytest.mark.parametrize(
    ("field", "value", "column"),
    [("rvsr_fraction", 0.4, "rvsr"), ("dt_rule", "corl", "dt"), ("dtsb_rule", "match", "dt-sb2")],
)
def test_a_target_field_one_column_reads_is_in_the_digest_of_runs_with_that_column(
    tmp_path: Path, field: str, value: object, column: str
) -> None:
    """``targets.rvsr_fraction``, ``dt_rule`` and ``dtsb_rule`` steer one column's evaluation: a run
    without that column computes the same with either value, a run with it does not."""
    import dataclasses

    from superb.pipeline.job import make_job
    from superb.pipeline.rundir import config_digest

    def digests(methods: str) -> tuple[str, str]:
        fields = {"datasets": ["hopper-medium"], "methods": methods, "seeds": [0]}
        (trial,) = spec_from_fields(fields, tmp_path / "s.toml", tmp_path / methods).trials
        plan, config = make_job(trial.options)
        targets = dataclasses.replace(config.targets, **{field: value})
        return config_digest(plan, config), config_digest(
            plan, dataclasses.replace(config, targets=targets)
        )

    without, changed = digests("rvs,superb")
    assert without == changed
    with_column, changed = digests(f"rvs,{column}")
    assert with_column != changed


@pytest.mark.parametrize(
    ("table_spec", "extra_spec"),
    [
        ("antmaze-table1", "antmaze-baselines"),
        ("gym-table1", "gym-baselines"),
        ("gym-time", "gym-time-dt"),
    ],
)
def test_the_baselines_are_the_tables_seeds_other_columns(
    tmp_path: Path, table_spec: str, extra_spec: str
) -> None:
    """experiments/<extra_spec>.toml's trials pool with <table_spec>.toml's of the same
    setting, dataset and seed (`superb report --pool`): the settings differ in their columns
    only."""
    from superb.pipeline.job import make_job
    from superb.pipeline.rundir import run_settings
    from superb.reporting.report import _settings_difference
    from superb.sweeps.spec import load_spec

    table = load_spec(ROOT / "experiments" / f"{table_spec}.toml", tmp_path / "t").trials
    extra = load_spec(ROOT / "experiments" / f"{extra_spec}.toml", tmp_path / "b").trials

    def where(t):
        return t.setting, t.options.dataset, t.seed

    for trial in extra:
        (same,) = [t for t in table if where(t) == where(trial)]
        settings = [run_settings(*make_job(t.options)) for t in (same, trial)]
        assert _settings_difference(*settings) is None
        assert not set(settings[0]["plan"]["methods"]) & set(settings[1]["plan"]["methods"])


def test_a_trial_another_sweep_process_finished_meanwhile_keeps_its_row(
    env_data: Path, no_ray: None, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    """Two sweeps of one spec into one folder: each writes trials.jsonl, and the rows of the
    one that finishes last include the other's trial."""
    import superb.sweeps.sweep as sweep

    spec = write_spec(tmp_path, ONE_DATASET)
    out = tmp_path / "out"
    real = sweep.execute_trial
    others = []

    def with_another_process(trial, progress=False):  # the other trial finishes meanwhile
        other = next(t for t in sweep_spec.trials if t.key != trial.key)
        others.append(real(other, progress=progress))
        return real(trial, progress=progress)

    from superb.sweeps.spec import load_spec

    sweep_spec = load_spec(spec, out)
    monkeypatch.setattr(sweep, "execute_trial", with_another_process)
    args = ["sweep", str(spec), "--out", str(out), "--quiet", "--bootstrap-reps", "20"]
    invoke([*args, "--max-trials", "1"], capsys)
    assert len(others) == 1 and others[0] is not None
    rows = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
    assert sorted(r["key"] for r in rows) == sorted(t.key for t in sweep_spec.trials)
    assert "2 of 2 trials finished" in (out / "summary.md").read_text()


def _tracked(pattern: str) -> list[Path]:
    """Files under ROOT matching ``pattern`` that git tracks (in a clean clone, the files
    there: what CI sees)."""
    try:
        listed = subprocess.run(
            ["git", "ls-files", "--", pattern], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.split()
    except (OSError, subprocess.CalledProcessError):  # not a git checkout: what is there
        return sorted(ROOT.glob(pattern))
    return [ROOT / name for name in listed]


def test_the_committed_sweep_trials_are_finished_trials_of_their_specs(tmp_path: Path) -> None:
    """experiments/NAME/sweep keeps finished trials only: a committed config.json without its
    results.json would make the next sweep resume stages that are not there, and a trial
    whose spec was edited since would be refused."""
    from superb.sweeps.spec import load_spec
    from superb.sweeps.sweep import trial_status

    configs = _tracked("experiments/*/sweep/runs/*/*/*/config.json")
    assert configs, "no committed sweep trials found"
    results = set(_tracked("experiments/*/sweep/runs/*/*/*/results.json"))
    trials = {}
    for path in sorted((ROOT / "experiments").glob("*.toml")):
        spec = load_spec(path, ROOT / "experiments" / path.stem / "sweep")
        trials.update({t.run_dir: t for t in spec.trials})
    for config in configs:
        run_dir = config.parent
        where = run_dir.relative_to(ROOT)
        assert run_dir in trials, f"{where}: no trial of experiments/*.toml writes here"
        assert run_dir / "results.json" in results, f"{where}: committed without results.json"
        assert trial_status(trials[run_dir]) == "done", f"{where}: not a finished trial of its spec"


def test_stage_finished_lists_finished_trials_only(tmp_path: Path) -> None:
    stage = load_script(ROOT / "experiments" / "stage_finished.py")
    runs = tmp_path / "experiments/x/sweep/runs/default/d"
    for trial, names in {
        "data0-seed0": ("config.json", "results.json", "metrics.csv", "metrics.jsonl", "x.msgpack"),
        "data0-seed1": ("config.json", "metrics.jsonl", "run.lock"),  # still running
    }.items():
        (runs / trial).mkdir(parents=True)
        for name in names:
            (runs / trial / name).write_text("{}")
    (tmp_path / "experiments/x/sweep/trials.jsonl").write_text("")
    listed = {str(p) for p in stage.finished_files(tmp_path)}
    done = "experiments/x/sweep/runs/default/d/data0-seed0"
    expected = {f"{done}/{n}" for n in ("config.json", "results.json", "metrics.csv")}
    assert listed == expected | {"experiments/x/sweep/trials.jsonl"}
