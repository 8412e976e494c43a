"""`superb run`, `superb report`, resume and `superb augment`, end to end on a tiny maze."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from superb.cli import main
from superb.data import Trajectories
from tests.conftest import invoke, tiny_overrides

TINY = tiny_overrides()
DATASET = "pointmaze-medium-stitch-singletask"


@pytest.fixture
def data_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    home = tmp_path / "data"
    monkeypatch.setenv("SUPERB_DATA", str(home))
    return home


def run_args(runs: Path) -> list[str]:
    return [
        "run",
        "--dataset",
        DATASET,
        "--data-size",
        "2000",
        "--methods",
        "bc,pbc,rvs,superb",
        "--iterations",
        "1,2",
        "--episodes",
        "2",
        "--eval-every",
        "1",
        "--runs-dir",
        str(runs),
        "--quiet",
        *TINY,
    ]


def only_run(runs: Path) -> Path:
    (run_dir,) = runs.iterdir()
    return run_dir


def comparable(results: dict) -> dict:
    """Results without wall times."""
    records = {
        column: [{k: v for k, v in record.items() if k != "seconds"} for record in column_records]
        for column, column_records in results["records"].items()
    }
    return {**{k: v for k, v in results.items() if k != "wall_seconds"}, "records": records}


def test_run_writes_everything_and_report_regenerates(
    data_home: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    runs = tmp_path / "runs"
    out = invoke(run_args(runs), capsys)
    run_dir = only_run(runs)
    for name in (
        "config.json",
        "metrics.jsonl",
        "metrics.csv",
        "results.json",
        "results.md",
        "seed-0/labels.npz",
        "seed-0/qrn-0.msgpack",
        "seed-0/qrn-2.msgpack",
        "seed-0/policy-bc.msgpack",
        "seed-0/policy-sb2.msgpack",
        "plots/iterations.png",
    ):
        assert (run_dir / name).is_file(), name

    def no_constants(name: str) -> None:
        raise AssertionError(f"results.json holds {name}: not strict JSON")

    results = json.loads((run_dir / "results.json").read_text(), parse_constant=no_constants)
    assert results["columns"] == ["bc", "pbc", "rvs", "sb1", "sb2"]
    # the data the run read, as a fresh load of the same dataset and seed hashes it
    from superb.envs import datasets

    fresh, _ = datasets.load(DATASET, size=2000, seed=0, progress=False)
    assert results["dataset_info"]["fingerprint"] == fresh.fingerprint()
    # the generated file, named as another machine finds it
    assert results["dataset_info"]["source"].startswith("$SUPERB_DATA/generated/")
    assert results["data_seed"] == 0
    # BC has no target: null, not NaN
    assert results["records"]["bc"][0]["last"]["start_target"] is None
    records = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    evaluations = [r for r in records if r["kind"] == "eval"]
    assert sorted((r["column"], r["epoch"]) for r in evaluations) == sorted(
        (c, e) for c in results["columns"] for e in (1, 2)
    )  # periodic evaluation: after each of the 2 epochs, each exactly once
    # training losses: every policy epoch, and every epoch (1) of every QRN fit (0, 1, 2)
    train = {(r["column"], r["step"]) for r in records if r["kind"] == "train"}
    expected = {(c, e) for c in results["columns"] for e in (1, 2)}
    expected |= {(f"qrn-{n}", 1) for n in range(3)}
    assert train == expected
    assert all(np.isfinite(r["loss"]) for r in records if r["kind"] == "train")
    for record in results["records"]["sb2"]:
        curve = record["curve"]
        assert [e["epoch"] for e in curve] == [1, 2] and record["last"] == curve[-1]
        # "best" is the first evaluation with the highest score (selection on the test score)
        top = max(e["score"] for e in curve)
        assert record["best"] == next(e for e in curve if e["score"] == top)
        assert 0.0 <= record["last"]["score"] <= 100.0
    # config.json is what --resume reads back: the plan and the overrides of the command line
    from superb.pipeline.rundir import load_run_config

    plan, config = load_run_config(run_dir)
    assert (plan.dataset, plan.data_size, plan.eval_episodes, plan.eval_every) == (
        DATASET,
        2000,
        2,
        1,
    )
    assert plan.methods == ("bc", "pbc", "rvs", "superb") and plan.iterations == (1, 2)
    assert (config.qrn.members, config.qrn.hidden, config.policy.epochs) == (2, (16,), 2)
    with np.load(run_dir / "seed-0" / "labels.npz") as labels:
        # the paper's guarantee: augmented labels dominate the Monte-Carlo ones
        assert (labels["labels_2"] >= labels["labels_0"] - 1e-9).all()
        assert (labels["labels_1"] >= labels["labels_0"] - 1e-9).all()
    table = (run_dir / "results.md").read_text().strip()
    assert table in out
    # the quick preset samples actions, and the table says so
    assert results["eval_actions"] == "sample" and "actions sampled from each policy" in table
    report = invoke(["report", str(run_dir), "--out", str(tmp_path / "plots")], capsys)
    assert report.startswith(table)
    # the label table names its run's dataset (a report over many runs prints one each)
    assert f"Labels per SUPERB iteration, {results['dataset']} (0 = Monte-Carlo):" in report
    assert (tmp_path / "plots" / "iterations.png").read_bytes()[:4] == b"\x89PNG"
    (calibration,) = (run_dir / "plots").glob("calibration-*.png")
    assert calibration.read_bytes()[:4] == b"\x89PNG"
    with np.load(run_dir / "seed-0" / "labels.npz") as labels:
        assert labels["true_values"].shape == labels["labels_0"].shape
        # the truth is an upper bound on every feasible return: Monte-Carlo labels of an
        # exploring behaviour policy sit at or below it (up to the max-speed approximation)
        assert np.mean(labels["labels_0"] <= labels["true_values"] + 1e-6) > 0.99


def test_resume_after_kill_matches_uninterrupted(
    data_home: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    straight = tmp_path / "straight"
    invoke(run_args(straight), capsys)
    expected = json.loads((only_run(straight) / "results.json").read_text())

    killed = tmp_path / "killed"
    env = {**os.environ, "SUPERB_DATA": str(data_home)}
    process = subprocess.Popen(
        [sys.executable, "-m", "superb.cli", *run_args(killed)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    marker = None
    while time.monotonic() < deadline and process.poll() is None:
        dirs = list(killed.glob("*/seed-0/rvs.json")) if killed.exists() else []
        if dirs:
            marker = dirs[0]
            break
        time.sleep(0.05)
    assert marker is not None, "the run finished or failed before it could be killed"
    process.send_signal(signal.SIGKILL)  # mid-run: after RvS, while SB(1) trains
    process.wait()
    run_dir = marker.parent.parent
    assert not (run_dir / "results.json").exists()
    invoke(["run", "--resume", str(run_dir), "--quiet"], capsys)
    resumed = json.loads((run_dir / "results.json").read_text())
    assert comparable(resumed) == comparable(expected)


def _metric_rows(run_dir: Path) -> list[dict]:
    lines = (run_dir / "metrics.jsonl").read_text().splitlines()
    rows = [json.loads(line) for line in lines]
    return sorted(rows, key=lambda r: (r["kind"], r["column"], r.get("epoch", r.get("step"))))


def test_resume_logs_each_record_once_and_retrains_a_damaged_checkpoint(
    data_home: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A run cut off during SB(2) (its evaluations logged, its record not written), whose RvS
    checkpoint was then truncated: resuming gives the uninterrupted run's results and metrics,
    every record once, and an RvS checkpoint that loads."""
    import shutil

    from superb.agents.rvs import load_policy

    straight = tmp_path / "straight"
    invoke(run_args(straight), capsys)
    done = only_run(straight)
    cut = tmp_path / "cut" / done.name
    shutil.copytree(done, cut)
    (cut / "results.json").unlink()
    (cut / "seed-0" / "sb2.json").unlink()  # SB(2)'s evaluations are in metrics.jsonl
    policy = cut / "seed-0" / "policy-rvs.msgpack"
    policy.write_bytes(policy.read_bytes()[:100])
    invoke(["run", "--resume", str(cut), "--quiet"], capsys)
    resumed = json.loads((cut / "results.json").read_text())
    assert comparable(resumed) == comparable(json.loads((done / "results.json").read_text()))
    assert _metric_rows(cut) == _metric_rows(done)
    load_policy(policy)


def test_augment_labels_equal_the_pipeline(
    data_home: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from superb.common.seeding import stage_seed
    from superb.core.augment import run_superb
    from superb.data.io import read_dataset
    from superb.envs import datasets
    from superb.pipeline.checks import resolve_labels
    from superb.pipeline.config import apply_overrides, get_preset

    out = tmp_path / "augmented.npz"
    overrides = [a for a in TINY if a != "--set"]
    invoke(
        ["augment", DATASET, str(out), "--iterations", "2", "--size", "2000", "--quiet", *TINY],
        capsys,
    )
    augmented = read_dataset(out)
    config = apply_overrides(get_preset("quick"), overrides)
    data, spec = datasets.load(DATASET, size=2000)
    setup = resolve_labels(config, spec, data)
    result = run_superb(
        data,
        setup,
        config.qrn,
        iterations=2,
        aggregate=config.augment.aggregate,
        top_k=config.augment.top_k,
        seed=stage_seed(0, 10),
        train_final_model=False,
    )
    np.testing.assert_array_equal(augmented.extras["returns_to_go"], result.labels[2])
    np.testing.assert_array_equal(augmented.extras["monte_carlo_returns"], result.labels[0])
    assert (augmented.extras["returns_to_go"] >= augmented.extras["monte_carlo_returns"]).all()
    np.testing.assert_array_equal(augmented.observations, data.observations)
    meta = json.loads(augmented.metadata["superb"])
    assert meta["iterations"] == 2 and meta["config"]["qrn"]["epochs"] == 1


def test_iql_column_uses_the_label_discount(
    data_home: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The quick preset's IQL follows the run's label discount (the registry's 0.997 for the
    point mazes, docs/design-notes.md), is evaluated like the RvS columns and gets its own
    column in the table."""
    from superb.agents.iql import load_iql

    runs = tmp_path / "runs"
    args = run_args(runs)
    args[args.index("bc,pbc,rvs,superb")] = "iql,rvs"
    tiny_iql = ["--set", "iql.steps=20", "--set", "iql.chunk_steps=10", "--set", "iql.hidden=[8]"]
    out = invoke([*args, *tiny_iql], capsys)
    run_dir = only_run(runs)
    results = json.loads((run_dir / "results.json").read_text())
    assert results["columns"] == ["rvs", "iql"]
    assert results["gamma"] == 0.997
    model = load_iql(run_dir / "seed-0" / "policy-iql.msgpack")
    assert model.config.discount == results["gamma"] and model.config.steps == 20
    (record,) = results["records"]["iql"]
    assert record["last"]["episodes"] == 2 and 0.0 <= record["last"]["success"] <= 1.0
    header = next(line for line in out.splitlines() if line.startswith("| task"))
    assert "IQL" in header and "RvS" in header


def test_pbc_ranks_recorded_trajectories_by_their_first_monte_carlo_label() -> None:
    """Three recorded trajectories; A reaches the goal at its 2nd step and is split there.

    Hand-computed with gamma 0.9 and floor -10: the Monte-Carlo label at each trajectory's
    first step is A -1, B -1 - 0.9 - 0.81 - 0.729 + 0.9^4 (-10) = -10, C -1 - 0.9 = -1.9. The
    top 30% (one of three) is A, all five of its steps, the part after the success included.
    Ranking the four fragments by summed reward would keep A's first fragment and C instead.
    """
    from superb.agents.rvs import top_fraction_mask
    from superb.core.augment import label_setup
    from superb.pipeline.stages import trajectory_scores

    rewards = np.array([-1, 0, -1, -1, -1, -1, -1, -1, -1, -1, -1, 0], dtype=float)
    timeouts = np.zeros(12, dtype=bool)
    timeouts[[4, 8]] = True
    terminals = np.zeros(12, dtype=bool)
    terminals[11] = True
    recorded = Trajectories.from_arrays(
        np.zeros((12, 2)), np.zeros((12, 2)), rewards, terminals, timeouts
    )
    success = rewards == 0
    data = recorded.terminate_at(success)
    assert data.num_episodes == 4 and recorded.num_episodes == 3
    setup = label_setup(data, gamma=0.9, end_rule="bootstrap", floor=-10.0)
    ids, scores = trajectory_scores(data, setup)
    np.testing.assert_array_equal(ids, [0] * 5 + [1] * 4 + [2] * 3)
    np.testing.assert_allclose(scores, [-1.0, -10.0, -1.9])
    keep = top_fraction_mask(ids, scores, 0.3)
    np.testing.assert_array_equal(np.flatnonzero(keep), [0, 1, 2, 3, 4])


def test_table2_ablations_are_columns_of_their_own(
    data_home: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """keep-original trains on SB labels and Monte-Carlo labels (every step twice); static
    conditions on the largest label + delta; undiscounted has its own labels: the stored
    rewards summed to the episode's end (paper rule: nothing after a timeout)."""
    from superb.agents.rvs import load_policy
    from superb.envs import datasets

    runs = tmp_path / "runs"
    args = run_args(runs)
    args[args.index("bc,pbc,rvs,superb")] = (
        "superb,superb-keep-original,superb-static,superb-undiscounted"
    )
    args[args.index("1,2")] = "1"
    invoke(args, capsys)
    run_dir = only_run(runs)
    results = json.loads((run_dir / "results.json").read_text())
    assert results["columns"] == ["sb1", "sb1-keep-original", "sb1-static", "sb1-undiscounted"]
    seed = run_dir / "seed-0"
    with np.load(seed / "labels.npz") as z:
        mc, sb = z["labels_0"], z["labels_1"]
    plain, kept = (
        load_policy(seed / "policy-sb1.msgpack"),
        load_policy(seed / "policy-sb1-keep-original.msgpack"),
    )
    np.testing.assert_allclose(float(plain.ret_mean), sb.mean(), rtol=1e-5)
    np.testing.assert_allclose(float(kept.ret_mean), np.concatenate([sb, mc]).mean(), rtol=1e-5)
    static = results["records"]["sb1-static"][0]["last"]["start_target"]
    # the quick preset: delta 20, targets clipped to the feasible [floor, 0]
    assert static == pytest.approx(min(sb.max() + 20.0, 0.0))
    data, _ = datasets.load(DATASET, size=2000)
    expected = np.zeros(data.num_steps)
    for lo, hi in zip(data.episode_starts[:-1], data.episode_starts[1:], strict=True):
        expected[lo:hi] = np.cumsum(data.rewards[lo:hi][::-1])[::-1]
    with np.load(seed / "labels-undiscounted.npz") as z:
        np.testing.assert_allclose(z["labels_0"], expected)
        assert (z["labels_1"] >= z["labels_0"] - 1e-9).all()
    assert (seed / "qrn-undiscounted-1.msgpack").is_file()
    table = (run_dir / "results.md").read_text()
    assert "SB(1) keep-orig" in table and "SB(1) static" in table and "SB(1) undisc." in table


def test_metrics_log_drops_a_half_written_last_line(tmp_path: Path) -> None:
    from superb.pipeline.metrics import MetricsLog

    whole = {"kind": "eval", "seed": 0, "column": "bc", "epoch": 1, "score": 0.0}
    (tmp_path / "metrics.jsonl").write_text(json.dumps(whole) + '\n{"kind": "ev')
    log = MetricsLog(tmp_path)
    assert log.records == [whole]
    log.add({"seed": 0, "column": "bc", "epoch": 2, "score": 5.0})
    log.close()
    lines = (tmp_path / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(line)["epoch"] for line in lines] == [1, 2]


def test_auto_iterations_trains_the_chosen_sb_n(
    data_home: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """SB(auto) is SB(N) for the N the rule picks from the saved labels: with SB(1) in the
    run it reuses SB(1)'s policy when N = 1; alone it trains SB(N) and nothing else."""
    from superb.core.stopping import StoppingRule, choose_iterations

    for iterations, name in (("1,auto:3", "both"), ("auto:3", "alone")):
        runs = tmp_path / name
        args = run_args(runs)
        args[args.index("--iterations") + 1] = iterations
        args[args.index("--methods") + 1] = "rvs,superb"
        out = invoke(args, capsys)
        run_dir = only_run(runs)
        results = json.loads((run_dir / "results.json").read_text())
        chosen = results["auto_iterations"]["0"]
        saved = np.load(run_dir / "seed-0" / "labels.npz")
        labels = [saved[f"labels_{n}"] for n in range(4) if f"labels_{n}" in saved.files]
        expected = choose_iterations(labels, StoppingRule(max_iterations=3))
        assert chosen["iterations"] == expected.iterations and "SB(auto)" in out
        record = results["records"]["sb-auto"][0]
        policies = sorted(p.name for p in (run_dir / "seed-0").glob("policy-sb*.msgpack"))
        if name == "both":
            wanted = {"policy-sb1.msgpack", f"policy-sb{expected.iterations}.msgpack"}
            assert set(policies) == wanted
            if expected.iterations == 1:
                assert record["last"] == results["records"]["sb1"][0]["last"]
        else:
            assert policies == [f"policy-sb{expected.iterations}.msgpack"]
            # stopped where the rule decided: no labels beyond the chosen N (+ the stall probe)
            assert len(labels) - 1 <= min(3, expected.iterations + 1)


class _FakeWandbRun:
    def __init__(self, **init: object) -> None:
        self.init, self.logged, self.finished = init, [], False

    def log(self, values: dict) -> None:
        self.logged.append(values)

    def finish(self) -> None:
        self.finished = True


def _small_run_args(runs: Path) -> list[str]:
    args = run_args(runs)
    args[args.index("--methods") + 1] = "rvs,superb"
    args[args.index("--iterations") + 1] = "1"
    return args


def test_wandb_logger_gets_the_run_directory_scalars_and_config(
    data_home: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    """--logger wandb: every evaluation in metrics.jsonl (the source of truth) reaches wandb
    with its value, with the run's config, offline by default."""
    import types

    runs_made: list[_FakeWandbRun] = []

    def init(**kwargs: object) -> _FakeWandbRun:
        runs_made.append(_FakeWandbRun(**kwargs))
        return runs_made[-1]

    fake = types.ModuleType("wandb")
    fake.init = init
    monkeypatch.setitem(sys.modules, "wandb", fake)
    monkeypatch.delenv("WANDB_MODE", raising=False)
    runs = tmp_path / "runs"
    invoke([*_small_run_args(runs), "--logger", "wandb"], capsys)
    run_dir = only_run(runs)
    (run,) = runs_made
    assert run.finished and run.init["mode"] == "offline" and run.init["dir"] == str(run_dir)
    saved = json.loads((run_dir / "config.json").read_text())
    assert run.init["config"]["qrn"] == saved["config"]["qrn"]
    assert list(run.init["config"]["plan"]["methods"]) == saved["plan"]["methods"]
    logged: dict[str, list[float]] = {}
    for values in run.logged:
        for key, value in values.items():
            logged.setdefault(key, []).append(value)
    records = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    evaluations = [r for r in records if r["kind"] == "eval"]
    assert evaluations
    for record in evaluations:
        key = f"seed{record['seed']}/{record['column']}/eval_score"
        assert record["score"] in logged[key]


def test_wandb_logger_offline_with_the_real_package(
    data_home: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    pytest.importorskip("wandb")
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_SILENT", "true")
    runs = tmp_path / "runs"
    invoke([*_small_run_args(runs), "--logger", "wandb"], capsys)
    (offline,) = (only_run(runs) / "wandb").glob("offline-run-*")
    (events,) = offline.glob("run-*.wandb")
    assert events.stat().st_size > 0


def test_unknown_logger_is_refused_before_anything_is_written(
    data_home: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    runs = tmp_path / "runs"
    with pytest.raises(SystemExit) as info:
        main([*_small_run_args(runs), "--logger", "mlflow"])
    assert info.value.code == 2
    assert "--logger: unknown logger 'mlflow'" in capsys.readouterr().err
    assert not runs.exists()


TINY_DT = [
    *("--set", "dt.embed_dim=8", "--set", "dt.num_layers=1", "--set", "dt.context=4"),
    *("--set", "dt.steps=20", "--set", "dt.chunk_steps=10", "--set", "dt.warmup_steps=5"),
    *("--set", "dt.batch_size=8"),
]


def test_dt_and_rvsr_columns_train_on_their_labels(
    data_home: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """DT on the Monte-Carlo labels and on SB(1)'s, RvS-R on average rewards-to-go with raw
    inputs and a constant target: the best average reward-to-go of the data (the point maze
    has no reference scores), checked against a plain loop over the episodes."""
    from superb.agents.dt import load_dt
    from superb.agents.rvs import load_policy
    from superb.envs import datasets

    runs = tmp_path / "runs"
    args = run_args(runs)
    args[args.index("bc,pbc,rvs,superb")] = "dt-superb,rvsr,dt,rvs"
    args[args.index("1,2")] = "1"
    out = invoke([*args, *TINY_DT], capsys)
    run_dir = only_run(runs)
    results = json.loads((run_dir / "results.json").read_text())
    assert results["columns"] == ["dt", "rvsr", "rvs", "dt-sb1"]
    seed = run_dir / "seed-0"
    for key in ("dt", "dt-sb1"):
        model = load_dt(seed / f"policy-{key}.msgpack")
        assert model.config.steps == 20 and model.config.context == 4
        (record,) = results["records"][key]
        assert record["last"]["episodes"] == 2 and record["last"]["epoch"] == 20
    rvsr = load_policy(seed / "policy-rvsr.msgpack")
    assert not rvsr.config.normalize_inputs and float(rvsr.ret_std) == 1.0
    data, _ = datasets.load(DATASET, size=2000)
    lengths = np.diff(data.episode_starts)
    best = -np.inf
    for lo, hi in zip(data.episode_starts[:-1], data.episode_starts[1:], strict=True):
        for t in range(hi - lo):
            best = max(best, data.rewards[lo + t : hi].sum() / (lengths.max() - t))
    (record,) = results["records"]["rvsr"]
    assert record["last"]["start_target"] == pytest.approx(best)
    header = next(line for line in out.splitlines() if line.startswith("| task"))
    assert all(name in header for name in ("DT", "RvS-R", "DT-SB(1)"))


def test_a_time_aware_run_saves_the_steps_its_return_model_read(
    data_home: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """With qrn.time_limit set, labels.npz holds each state's step since its episode's reset
    (checked against a loop over the episodes), so that the saved return models can be
    queried afterwards; the run's SB(1) acts on dynamic targets that read the step too."""
    from superb.core.qrn import load_qrn, propose_labels
    from superb.envs import datasets

    runs = tmp_path / "runs"
    args = run_args(runs)
    args[args.index("bc,pbc,rvs,superb")] = "superb"
    args[args.index("1,2")] = "1"
    invoke([*args, "--set", "qrn.time_limit=1000"], capsys)
    run_dir = only_run(runs)
    (record,) = json.loads((run_dir / "results.json").read_text())["records"]["sb1"]
    assert record["last"]["episodes"] == 2
    data, _ = datasets.load(DATASET, size=2000)
    expected = np.zeros(len(data.rewards), dtype=np.int64)
    for lo, hi in zip(data.episode_starts[:-1], data.episode_starts[1:], strict=True):
        expected[lo:hi] = range(hi - lo)
    with np.load(run_dir / "seed-0" / "labels.npz") as saved:
        assert np.array_equal(saved["steps"], expected)
        states, steps = saved["observations"], saved["steps"]
    model = load_qrn(run_dir / "seed-0" / "qrn-0.msgpack")
    assert model.config.time_limit == 1000
    assert propose_labels(model, states, steps=steps).shape == (len(expected),)


def test_cql_column_trains_with_corl_maze_settings(
    data_home: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """CQL beside IQL: its own column and checkpoint, CORL's discount 0.99 (not the run's
    label discount, 0.997 here) and, on a point maze, CORL's maze2d CQL (Lagrange gap 5, the
    point maze's success - 1 rewards kept: r - 1 of the raw 0/1); AntMaze's preset turns the
    same rewards into CORL's 10 r - 5."""
    from superb.agents.cql import load_cql
    from superb.envs import datasets
    from superb.pipeline.config import get_preset
    from superb.pipeline.stages import cql_rewards

    runs = tmp_path / "runs"
    args = run_args(runs)
    args[args.index("bc,pbc,rvs,superb")] = "cql,bc"
    tiny = ["cql.steps=20", "cql.chunk_steps=10", "cql.actor_hidden=[8]", "cql.critic_hidden=[8]"]
    invoke([*args, *(a for t in tiny for a in ("--set", t))], capsys)
    run_dir = only_run(runs)
    results = json.loads((run_dir / "results.json").read_text())
    assert results["columns"] == ["bc", "cql"]
    model = load_cql(run_dir / "seed-0" / "policy-cql.msgpack")
    assert results["gamma"] == 0.997 and model.config.discount == 0.99
    assert model.config.steps == 20
    assert (model.config.target_action_gap, model.config.cql_alpha) == (5.0, 10.0)
    (record,) = results["records"]["cql"]
    assert record["last"]["episodes"] == 2
    data, _ = datasets.load(DATASET, size=2000)
    assert np.isin(data.rewards, (-1.0, 0.0)).all()  # success - 1
    rewards = np.append(data.rewards, 0.0)  # a success too (this small set has none)

    # what cql_rewards reads of a stage's context
    def context(rewards: np.ndarray, preset: str) -> SimpleNamespace:
        setup = SimpleNamespace(rewards=rewards)
        return SimpleNamespace(spec=None, data=data, setup=setup, config=get_preset(preset))

    np.testing.assert_allclose(cql_rewards(context(rewards, "quick")), rewards)
    ant = cql_rewards(context(rewards, "quick-antmaze"))
    np.testing.assert_allclose(ant, np.where(rewards == 0.0, 5.0, -5.0))
    dense = cql_rewards(context(rewards / 2, "quick-antmaze"))
    np.testing.assert_allclose(dense, rewards / 2)  # not a sparse task


class _Stopped(Exception):
    pass


def test_a_column_stopped_mid_training_continues_from_its_saved_state(
    data_home: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch
) -> None:
    """SB(2) stopped after its first of two epochs (its training state saved after every
    epoch, its first evaluation done): resuming trains only the second epoch and ends with the
    uninterrupted run's results and metrics, every record once, the training state removed;
    the column's seconds count both sittings (the first made to last 1000 s by its clock)."""
    import superb.agents.rvs as rvs
    from superb.cli import main
    from superb.pipeline import stages

    straight = tmp_path / "straight"
    invoke(run_args(straight), capsys)
    done = only_run(straight)

    monkeypatch.setattr(stages, "TRAINING_SAVE_EVERY_S", 0.0)
    logger = stages._train_logger
    offset = [0.0]
    monkeypatch.setattr(
        stages, "time", SimpleNamespace(perf_counter=lambda: time.perf_counter() + offset[0])
    )

    def stopping(ctx, seed, column):
        record = logger(ctx, seed, column)

        def log(step, info):
            record(step, info)
            if column == "sb2" and step == 1:
                offset[0] = 1000.0  # before the state is saved after epoch 1
            if column == "sb2" and step == 2:
                raise _Stopped

        return log

    monkeypatch.setattr(stages, "_train_logger", stopping)
    with pytest.raises(_Stopped):
        main(run_args(tmp_path / "cut"))
    cut = only_run(tmp_path / "cut")
    saved = cut / "seed-0" / "training-sb2.msgpack"
    assert saved.exists() and not (cut / "seed-0" / "sb2.json").exists()

    monkeypatch.setattr(stages, "_train_logger", logger)
    monkeypatch.setattr(stages, "time", time)
    epochs_trained = []
    train_epoch = rvs._train_epoch
    monkeypatch.setattr(
        rvs, "_train_epoch", lambda *a, **k: epochs_trained.append(1) or train_epoch(*a, **k)
    )
    invoke(["run", "--resume", str(cut), "--quiet"], capsys)
    assert len(epochs_trained) == 1
    resumed = json.loads((cut / "results.json").read_text())
    assert comparable(resumed) == comparable(json.loads((done / "results.json").read_text()))
    assert _metric_rows(cut) == _metric_rows(done)
    assert not list(cut.glob("seed-0/training-*"))  # every model saved, no state left over
    (sb2,) = resumed["records"]["sb2"]
    assert 1000.0 < sb2["seconds"] < 1100.0
