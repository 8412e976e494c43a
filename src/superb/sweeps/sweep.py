"""``superb sweep``: every trial of a spec (:mod:`superb.sweeps.spec`), on Ray Tune
or one after another in this process, then one summary over all of them.

Each trial runs the stages of ``superb run`` in-process (in a Ray worker, or here) and writes
an ordinary run directory. Resuming needs no scheduler state: a trial whose run directory has
``results.json`` is finished and skipped, one with only ``config.json`` is resumed from its
last finished stage (``superb run --resume``'s rule), so a killed sweep restarts with the
same command. A trial whose run directory was started under other settings is refused (the
spec was edited: the old stages would mix with the new).

With Ray (``pip install 'superb[ray]'``) the trials are Tune trials: ``ray.init()`` on this
machine by default (one trial per ``resources.cpu`` cores), or ``address`` to join a running
cluster. Workers are not bound to cores by default: XLA then uses every core of the machine
in each trial, exactly as ``superb run`` does, so a trial's numbers equal a plain run's on the
same machine (XLA's results depend on its thread count). ``resources.pin_cores = true`` binds
each worker to cores of its own (:func:`pin_to_free_cores`): no oversubscription on a
many-core machine, at the price of numbers that equal a run on that many cores instead.

Outputs, written atomically: ``OUT/trials.jsonl`` (one row per finished trial: its scores,
wall time and run folder relative to ``OUT``), ``OUT/summary.md`` (per setting, the Table-1
table pooled over dataset and training seeds and rliable's aggregates over datasets; then
every trial), ``OUT/sweep.json`` (the spec and, per invocation, engine, trials run and wall
time) and ``OUT/plots/``.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import time
import traceback
from collections.abc import Callable
from datetime import datetime
from pathlib import Path
from typing import Any

from superb.common import jsonio
from superb.common.atomic import write_text
from superb.common.jsonio import read_json
from superb.common.tables import markdown_table
from superb.errors import SuperbError
from superb.pipeline.columns import Column
from superb.sweeps.spec import Resources, SweepSpec, Trial

__all__ = [
    "ENGINES",
    "check_trials",
    "execute_trial",
    "ray_available",
    "run_sweep",
    "trial_status",
    "write_summary",
]

ENGINES = ("auto", "ray", "serial")
log = logging.getLogger("superb")

Row = dict[str, Any]
OnDone = Callable[[Row], None]


def ray_available() -> bool:
    try:
        import ray  # noqa: F401
        from ray import tune  # noqa: F401
    except ImportError:
        return False
    return True


def trial_status(trial: Trial) -> str:
    """``done`` (results.json), ``partial`` (started: resumes), ``running`` (started, and
    another process holds its run's lock: left alone), ``new``, or ``edited``: its
    run directory was started with other settings than the spec gives the trial now. The
    stored settings are read as ``--resume`` reads them (a hand-edited ``config.json`` is an
    error naming it), so a run started by an older version, whose config lacks the fields
    added since, compares with those fields at their defaults."""
    from superb.pipeline.job import make_job
    from superb.pipeline.rundir import config_digest, load_run_config, lock_holder

    if not (trial.run_dir / "config.json").exists():  # its run may have just taken the lock
        return "running" if lock_holder(trial.run_dir) is not None else "new"
    stored = load_run_config(trial.run_dir)
    if config_digest(*stored) != config_digest(*make_job(trial.options)):
        return "edited"
    if (trial.run_dir / "results.json").exists():
        return "done"
    return "running" if lock_holder(trial.run_dir) is not None else "partial"


def execute_trial(trial: Trial, progress: bool = False) -> Row | None:
    """Run (or resume, or just read) one trial in this process; its summary row. A failure
    is a row with ``error`` (the message; the traceback goes to ``RUN_DIR/error.txt``). None
    when another process runs the trial (it holds the run's lock, found before starting or
    when taking the lock): that is no failure of this sweep's, and the trial's row comes
    from whoever finishes it (a sweep of the same ``--out``, or the next one)."""
    from superb.pipeline.rundir import RunLocked

    start = time.perf_counter()
    try:
        if (status := trial_status(trial)) == "running":
            log.info("%s: running in another process, left to it", trial.key)
            return None
        results = _results(trial, status, progress)
    except RunLocked:
        log.info("%s: started by another process just now, left to it", trial.key)
        return None
    except Exception as error:  # one failed trial does not stop the sweep
        message = str(error) if isinstance(error, SuperbError) else repr(error)
        if not isinstance(error, SuperbError):
            trial.run_dir.mkdir(parents=True, exist_ok=True)
            write_text(trial.run_dir / "error.txt", traceback.format_exc())
            message += f" (traceback: {trial.run_dir / 'error.txt'})"
        return {**_identity(trial), "error": message, "seconds": time.perf_counter() - start}
    (trial.run_dir / "error.txt").unlink(missing_ok=True)  # an earlier failure's
    return trial_row(trial, results)


def _results(trial: Trial, status: str, progress: bool) -> dict[str, Any]:
    """The trial's results: read when ``status`` (its :func:`trial_status`) is done, else
    run or resumed."""
    from superb.pipeline.job import make_job
    from superb.pipeline.run import prepare_inputs, run_experiment

    if status == "done":
        return _read(trial)
    plan, config = make_job(trial.options)
    inputs = prepare_inputs(plan, config, progress=progress)
    trial.run_dir.mkdir(parents=True, exist_ok=True)
    return run_experiment(plan, config, trial.run_dir, inputs=inputs, progress=progress)


def _read(trial: Trial) -> dict[str, Any]:
    """A finished trial's results.json, checked as the summary reads it."""
    from superb.reporting.readback import read_results

    return read_results(trial.run_dir, tables=False)


def _identity(trial: Trial) -> Row:
    return {
        "key": trial.key,
        "setting": trial.setting,
        "dataset": trial.options.dataset,
        "data_seed": trial.data_seed,
        "seed": trial.seed,
        "run_dir": str(trial.run_dir),
    }


def trial_row(trial: Trial, results: dict[str, Any]) -> Row:
    """A finished trial: its last score (and final distance, mazes) per column, wall time."""
    scores, distances = {}, {}
    for column in results["columns"]:
        (record,) = results["records"][column]
        last = record.get("last") or {}
        scores[column] = _finite(last.get("score"))
        distances[column] = _finite(last.get("final_distance"))
    return {
        **_identity(trial),
        "scores": scores,
        "final_distances": distances,
        "seconds": results["wall_seconds"],
    }


def _finite(value: Any) -> float | None:
    return float(value) if value is not None and math.isfinite(float(value)) else None


def describe(row: Row) -> str:
    """One line for a finished trial: its scores per column, or its error."""
    if "error" in row:
        return f"{row['key']}: FAILED: {row['error']}"
    cells = [
        f"{Column.parse(k).name} {'-' if v is None else f'{v:.0f}'}"
        for k, v in row["scores"].items()
    ]
    return f"{row['key']}: {', '.join(cells)} ({row['seconds']:.0f} s)"


# ------------------------------------------------------------------------ engines
def run_serial(trials: list[Trial], on_done: OnDone, progress: bool) -> None:
    """The trials one after another in this process. A trial another process started since
    the sweep began (its run is locked: e.g. a second sweep of the same spec) is left to it,
    with no row: it is not this sweep's failure."""
    for trial in trials:
        if (row := execute_trial(trial, progress=progress)) is not None:
            on_done(row)


def thread_env(cpus: float) -> dict[str, str]:
    """Environment for a bound worker: OpenMP and BLAS limited to the trial's CPUs."""
    threads = str(max(1, int(cpus)))
    return {"OMP_NUM_THREADS": threads, "OPENBLAS_NUM_THREADS": threads, "MKL_NUM_THREADS": threads}


_held_cores: list[Any] = []  # the open lock of this process's cores (held for its lifetime)


def pin_to_free_cores(cpus: float, lock_dir: Path | None = None) -> list[int] | None:
    """Bind this process to ``cpus`` cores of this machine that no other sweep worker holds;
    the cores, or None when all are taken (the process then runs unbound).

    XLA's CPU backend sizes its thread pool to the cores a process may use and has no flag
    for it, so two unbound trials on two cores each run two compute threads and fight over
    both. Cores go in slots of ``cpus``; a slot is held by an exclusive lock on a file, which
    the system releases when the process dies. Must run before JAX computes anything here."""
    import fcntl
    import tempfile

    if _held_cores:  # a reused Ray worker keeps its cores
        return sorted(os.sched_getaffinity(0))
    available = sorted(os.sched_getaffinity(0))
    width = max(1, int(cpus))
    folder = lock_dir or Path(tempfile.gettempdir()) / "superb-sweep-cores"
    folder.mkdir(parents=True, exist_ok=True)
    for slot in range(len(available) // width):
        handle = (folder / f"slot-{slot}-of-{width}.lock").open("w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        cores = available[slot * width : (slot + 1) * width]
        _bind_every_thread(cores)
        _held_cores.append(handle)
        return cores
    return None


def _bind_every_thread(cores: list[int]) -> None:
    """``sched_setaffinity`` binds one thread; bind each thread this process already has (a
    Ray worker runs the trial in a thread of its own; threads started later inherit)."""
    for task in Path("/proc/self/task").iterdir():
        with contextlib.suppress(OSError, ValueError):  # a thread that ended meanwhile
            os.sched_setaffinity(int(task.name), cores)


def _ray_trainable(config: dict[str, Any]) -> None:
    """A Tune trial: one sweep trial in this Ray worker, its row reported as JSON."""
    from ray import tune

    if config["pin_cores"]:
        pin_to_free_cores(config["cpus"])
    logging.getLogger("superb").setLevel(logging.WARNING)
    trial = Trial.from_json(config["trial"])
    row = execute_trial(trial, progress=False)  # None: another process runs it
    tune.report({"key": trial.key, "row": json.dumps(jsonio.strict_json(row))})


def ray_env(resources: Resources) -> dict[str, str]:
    """The environment every trial's worker gets: the data folder (absolute: Tune may start a
    worker elsewhere), no GPU for a CPU trial (JAX would otherwise claim most of every GPU's
    memory in each worker), no up-front GPU memory grab for a trial on a fraction of a GPU,
    and the thread limits of a bound worker."""
    from superb.envs.registry import cache_dir

    env = {"SUPERB_DATA": str(cache_dir().resolve()), "RAY_CHDIR_TO_TRIAL_DIR": "0"}
    for key in ("JAX_PLATFORMS", "XLA_PYTHON_CLIENT_PREALLOCATE", "XLA_PYTHON_CLIENT_MEM_FRACTION"):
        if key in os.environ:
            env[key] = os.environ[key]
    if resources.gpu == 0:
        env.setdefault("JAX_PLATFORMS", "cpu")
    elif resources.gpu < 1:
        env.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
    if resources.pin_cores:
        env.update(thread_env(resources.cpu))
    return env


def local_resources() -> dict[str, float]:
    """This machine's CPUs and GPUs as a local Ray counts them, found without starting Ray:
    CPUs as the system reports them (Ray counts no more), NVIDIA GPUs as the driver lists
    them, or as many as ``CUDA_VISIBLE_DEVICES`` names."""
    visible = os.environ.get("CUDA_VISIBLE_DEVICES")
    if visible is not None:
        gpus = len([d for d in visible.split(",") if d.strip() and d.strip() != "-1"])
    else:
        listed = Path("/proc/driver/nvidia/gpus")
        gpus = len(list(listed.iterdir())) if listed.is_dir() else 0
    return {"CPU": float(os.cpu_count() or 1), "GPU": float(gpus)}


def _check_engine(engine: str, address: str | None) -> bool:
    """Refuse an engine that cannot run here; whether Ray is installed."""
    if engine not in ENGINES:
        raise SuperbError(f"--engine must be one of {', '.join(ENGINES)}, got '{engine}'")
    if engine == "serial" and address:
        raise SuperbError("--address joins a Ray cluster: it does not go with --engine serial")
    has_ray = ray_available()
    if (engine == "ray" or address) and not has_ray:
        raise SuperbError("Ray is not installed: pip install 'superb[ray]' (or --engine serial)")
    return has_ray


def check_trials(
    trials: list[Trial],
    resources: Resources,
    engine: str,
    address: str | None,
    where: str = "the spec",
) -> None:
    """Everything that would stop ``trials`` from running here, checked before any of them
    starts (and by ``--dry-run``, which then fails where the run would): the engine, each
    dataset (a missing file, a cache that cannot be written), and the resources a trial asks
    of a local Ray."""
    from superb.pipeline.checks import check_dataset_available

    has_ray = _check_engine(engine, address)
    seen = set()
    for trial in trials:
        options = trial.options
        key = (options.dataset, options.data_size, options.data_seed)
        if key not in seen:
            seen.add(key)
            try:
                check_dataset_available(*key)
            except SuperbError as error:
                raise SuperbError(f"{where}: trial {trial.key}: {error}") from None
    if trials and engine != "serial" and has_ray and address is None:
        _concurrency(resources, local_resources(), local=True, where=where)


def _concurrency(
    resources: Resources, available: dict[str, float], local: bool, where: str = "the spec"
) -> int:
    """Trials that fit at once (at most ``max_concurrent``); a local Ray that cannot fit one
    is refused (Tune would wait for the resources forever, saying nothing)."""
    fits = [available.get("CPU", 0.0) / resources.cpu]
    if resources.gpu > 0:
        fits.append(available.get("GPU", 0.0) / resources.gpu)
    if local and min(fits) < 1:
        raise SuperbError(
            f"{where}: field 'resources': a trial asks for {resources.cpu:g} CPU and "
            f"{resources.gpu:g} GPU, this machine has {available.get('CPU', 0):g} CPU and "
            f"{available.get('GPU', 0):g} GPU"
        )
    fit = max(1, int(min(fits)))
    return fit if resources.max_concurrent is None else min(fit, resources.max_concurrent)


def run_ray(
    trials: list[Trial],
    on_done: OnDone,
    resources: Resources,
    out: Path,
    address: str | None,
    where: str = "the spec",
) -> int:
    """The trials as Ray Tune trials; the number that may run at once. Rows reach
    ``on_done`` as trials finish; with a Ray Client address (``ray://``) Tune's callbacks run
    on the cluster, so the rows are read from the run directories once Tune is done."""
    os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")  # Tune's quiet reporter with verbose=0
    os.environ["RAY_CHDIR_TO_TRIAL_DIR"] = "0"  # relative dataset paths stay valid
    import ray
    from ray import tune

    started = not ray.is_initialized()
    if started:
        ray.init(
            address=address or "local",
            include_dashboard=False,
            log_to_driver=False,
            configure_logging=False,
            runtime_env={"env_vars": ray_env(resources)},
        )
    reported: set[str] = set()

    def report(row: Row) -> None:
        reported.add(row["key"])
        on_done(row)

    by_key = {t.key: t for t in trials}

    class Reporter(tune.Callback):
        def on_trial_result(
            self, iteration: int, trials: Any, trial: Any, result: Any, **_: Any
        ) -> None:
            reported.add(result["key"])
            if (row := json.loads(result["row"])) is not None:  # None: run elsewhere
                report(row)

        def on_trial_error(self, iteration: int, trials: Any, trial: Any, **_: Any) -> None:
            key = Trial.from_json(trial.config["trial"]).key
            report({**_identity(by_key[key]), "error": "its Ray worker failed", "seconds": 0.0})

    try:
        available = ray.cluster_resources()
        concurrent = _concurrency(resources, available, local=address is None, where=where)
        trainable = tune.with_resources(
            _ray_trainable, {"cpu": resources.cpu, "gpu": resources.gpu}
        )
        space = {
            "trial": tune.grid_search([t.to_json() for t in trials]),
            "cpus": resources.cpu,
            "pin_cores": resources.pin_cores,
        }
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
        tuner = tune.Tuner(
            trainable,
            param_space=space,
            tune_config=tune.TuneConfig(
                reuse_actors=True,  # a worker keeps its JAX (import, compiled functions)
                max_concurrent_trials=resources.max_concurrent,
                trial_name_creator=lambda t: f"trial-{t.trial_id}",
                trial_dirname_creator=lambda t: f"trial-{t.trial_id}",
            ),
            run_config=tune.RunConfig(
                storage_path=str((out / "tune").resolve()),
                name=f"tune-{stamp}",
                verbose=0,
                callbacks=[Reporter()],
            ),
        )
        tuner.fit()
    finally:
        if started:
            ray.shutdown()

    for trial in trials:  # rows the callbacks did not bring here (Ray Client)
        if trial.key in reported:
            continue
        try:
            status = trial_status(trial)
            if status == "running":  # another process's trial
                continue
            row = (
                trial_row(trial, _read(trial))
                if status == "done"
                else {**_identity(trial), "error": "did not finish", "seconds": 0.0}
            )
        except SuperbError as error:  # e.g. its config.json edited meanwhile
            row = {**_identity(trial), "error": str(error), "seconds": 0.0}
        on_done(row)
    return concurrent


# ------------------------------------------------------------------------ the sweep
def run_sweep(
    spec: SweepSpec,
    out: Path,
    *,
    engine: str = "auto",
    address: str | None = None,
    settings: list[str] | None = None,
    datasets: list[str] | None = None,
    seeds: list[int] | None = None,
    max_trials: int | None = None,
    progress: bool = True,
    echo: Callable[[str], None] = print,
) -> dict[str, Row]:
    """Run every unfinished trial of ``spec`` (of the named ``settings``, ``datasets`` and
    training ``seeds`` only, and the first ``max_trials`` of them in spec order, when given)
    into ``out``; the row of every finished trial of the whole spec, by key."""

    has_ray = _check_engine(engine, address)
    chosen = spec.only(settings, datasets=datasets, seeds=seeds)
    statuses = {t.key: trial_status(t) for t in spec.trials}
    if edited := [t for t in spec.trials if statuses[t.key] == "edited"]:
        raise SuperbError(
            f"{edited[0].run_dir / 'config.json'}: field 'digest': {len(edited)} trial(s), "
            f"{edited[0].key} first, were started with other settings than the spec gives "
            "now (was the spec edited?): use another --out, or remove those run directories"
        )
    pending = [t for t in chosen.trials if statuses[t.key] in ("partial", "new")][:max_trials]
    check_trials(pending, spec.resources, engine, address, str(spec.path))
    counts = {
        s: sum(statuses[t.key] == s for t in chosen.trials)
        for s in ("done", "partial", "new", "running")
    }
    echo(
        f"{len(chosen.trials)} trials: {counts['done']} finished, {counts['partial']} to resume, "
        f"{counts['new']} new"
        + (f", {counts['running']} running in another process" if counts["running"] else "")
        + (f"; running {len(pending)} (--max-trials)" if max_trials is not None else "")
    )
    rows = {t.key: trial_row(t, _read(t)) for t in spec.trials if statuses[t.key] == "done"}
    use_ray = bool(pending) and engine != "serial" and has_ray
    if pending and engine == "auto" and not has_ray:
        echo(
            "Ray is not installed (pip install 'superb[ray]'): running the trials one after "
            "another in this process"
        )
    _prepare_data(pending, progress)
    started = datetime.now().isoformat(timespec="seconds")
    start = time.perf_counter()
    finished = 0

    def on_done(row: Row) -> None:
        nonlocal finished
        finished += 1
        rows[row["key"]] = row
        rows.update(_finished_elsewhere(spec, rows))
        _write_rows(out, spec, rows)
        elapsed = (time.perf_counter() - start) / 60
        echo(f"[{finished}/{len(pending)}, {elapsed:.1f} min] {describe(row)}")

    concurrent = 1
    if use_ray:
        concurrent = run_ray(pending, on_done, spec.resources, out, address, str(spec.path))
    elif pending:
        run_serial(pending, on_done, progress)
    if pending:
        _record_invocation(
            out,
            spec,
            {
                "started": started,
                "engine": "ray" if use_ray else "serial",
                "address": address,
                "concurrent_trials": concurrent,
                "trials_run": finished,
                "wall_seconds": time.perf_counter() - start,
            },
        )
    rows.update(_finished_elsewhere(spec, rows))
    _write_rows(out, spec, rows)  # the trials finished now: a removed trial's row goes too
    return rows


def _finished_elsewhere(spec: SweepSpec, rows: dict[str, Row]) -> dict[str, Row]:
    """The rows of trials that another process of this spec (a second ``superb sweep`` into
    the same folder) finished since this one began: the rows and summary written here then
    leave none of them out."""

    found = {}
    for trial in spec.trials:
        if trial.key not in rows and (trial.run_dir / "results.json").exists():
            with contextlib.suppress(SuperbError):  # e.g. being written: the next write has it
                found[trial.key] = trial_row(trial, _read(trial))
    return found


def _prepare_data(trials: list[Trial], progress: bool) -> None:
    """Generate (and cache) every dataset the trials need, once, before any trial starts:
    parallel trials then only read the cache, and a bad dataset fails here."""
    from superb.envs import datasets
    from superb.pipeline.job import make_job

    seen = set()
    for trial in trials:
        plan, _ = make_job(trial.options)
        key = (plan.dataset, plan.data_size, plan.data_seed)
        if key not in seen:
            seen.add(key)
            datasets.load(plan.dataset, size=plan.data_size, seed=plan.data_seed, progress=progress)


def _write_rows(out: Path, spec: SweepSpec, rows: dict[str, Row]) -> None:
    """``trials.jsonl``, each row's ``run_dir`` relative to the sweep folder (which can be
    moved or committed)."""
    lines = [
        jsonio.dumps({**rows[t.key], "run_dir": _relative(Path(rows[t.key]["run_dir"]), out)})
        for t in spec.trials
        if t.key in rows
    ]
    write_text(out / "trials.jsonl", "\n".join(lines) + "\n")


def _record_invocation(out: Path, spec: SweepSpec, invocation: dict[str, Any]) -> None:
    path = out / "sweep.json"
    record = read_json(path, "a sweep folder's record") if path.exists() else {"invocations": []}
    record["spec"] = _relative(spec.path, Path.cwd())
    record["trials"] = len(spec.trials)
    record["invocations"].append(invocation)
    write_text(path, jsonio.dumps(record, indent=1))


def _relative(path: Path, folder: Path) -> str:
    """``path`` relative to ``folder`` when it lies inside it, else as given."""
    resolved, base = path.resolve(), folder.resolve()
    return resolved.relative_to(base).as_posix() if resolved.is_relative_to(base) else str(path)


# ------------------------------------------------------------------------ the summary
def write_summary(spec: SweepSpec, out: Path, rows: dict[str, Row], reps: int = 2000) -> str:
    """``OUT/summary.md`` and the aggregate plots per setting; the Markdown."""
    from superb.pipeline.results import results_table
    from superb.reporting.report import aggregate_table, plot_aggregate, plot_profiles, pool_runs
    from superb.reporting.statistics import aggregate_metrics

    finished = [t for t in spec.trials if t.key in rows and "error" not in rows[t.key]]
    parts = [f"# Sweep {spec.path.name}: {len(finished)} of {len(spec.trials)} trials finished"]
    for setting in spec.settings:
        trials = [t for t in finished if t.setting == setting]
        if not trials:
            continue
        datasets = list(dict.fromkeys(t.options.dataset for t in trials))
        pooled = [
            pool_runs([_read(t) for t in trials if t.options.dataset == d], d) for d in datasets
        ]
        # rliable needs as many runs on every dataset: those with the most finished runs
        most = max(len(p["seeds"]) for p in pooled)
        complete = [p for p in pooled if len(p["seeds"]) == most]
        stats = aggregate_metrics(complete, reps=reps)
        parts += [
            f"## Setting `{setting}`",
            "Each row pools the dataset's trials: one run per (dataset seed, training seed).",
            results_table(pooled),
            aggregate_table(stats),
        ]
        if short := [f"{p['dataset']} ({len(p['seeds'])})" for p in pooled if p not in complete]:
            parts.append(
                f"The aggregate leaves out the datasets with fewer than {most} finished runs: "
                + ", ".join(short)
                + "."
            )
        for plot in (plot_aggregate, plot_profiles):
            name = plot.__name__.removeprefix("plot_")
            if path := plot(stats, out / "plots" / f"{setting}-{name}.png"):
                parts.append(f"![{setting} {name}]({path.relative_to(out)})")
    parts += ["## Trials", _trials_table(spec, rows)]
    if (record := out / "sweep.json").exists():
        parts += ["## Invocations", _invocations_table(read_json(record, "a sweep record"))]
    text = "\n\n".join(parts) + "\n"
    write_text(out / "summary.md", text)
    return text


def _trials_table(spec: SweepSpec, rows: dict[str, Row]) -> str:
    keys = [k for t in spec.trials if (row := rows.get(t.key)) for k in row.get("scores", {})]
    columns = sorted(set(keys), key=lambda k: Column.parse(k).order)
    table = []
    for trial in spec.trials:
        row = rows.get(trial.key)
        if row is None:
            table.append([trial.key, "not run", *[""] * len(columns)])
        elif "error" in row:
            table.append([trial.key, f"failed: {row['error']}", *[""] * len(columns)])
        else:
            scores = row["scores"]
            cells = ["" if scores.get(c) is None else f"{scores[c]:.0f}" for c in columns]
            table.append([trial.key, f"{row['seconds']:.0f}", *cells])
    names = [Column.parse(c).name for c in columns]
    return markdown_table(["trial", "wall s", *names], table)


def _invocations_table(record: dict[str, Any]) -> str:
    rows = [
        [
            i["started"],
            i["engine"] + (f" ({i['address']})" if i.get("address") else ""),
            i["concurrent_trials"],
            i["trials_run"],
            f"{i['wall_seconds'] / 60:.1f}",
        ]
        for i in record["invocations"]
    ]
    return markdown_table(["started", "engine", "at once", "trials run", "wall min"], rows)
