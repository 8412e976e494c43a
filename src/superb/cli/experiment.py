"""``superb run`` (the main job), ``superb evaluate`` (a run's policies evaluated again) and
``superb augment`` (a dataset written again with SUPERB's labels)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from superb.cli.shared import Size, selection, setup_logging
from superb.common.tables import markdown_table
from superb.errors import SuperbError
from superb.pipeline.config import PRESETS
from superb.pipeline.job import (
    DEFAULT_ITERATIONS,
    DEFAULT_METHODS,
    DEFAULT_PRESET,
    DEFAULT_SEEDS,
    DEMO_DATASET,
    parse_seeds,
)

__all__ = ["augment", "evaluate", "run"]

PRESET_HELP = "One of: " + ", ".join(sorted(PRESETS)) + "."


def run(
    dataset: Annotated[str, typer.Option(help="Dataset name or path.")] = DEMO_DATASET,
    methods: Annotated[
        str,
        typer.Option(
            help="Comma list of bc, pbc, dt, rvsr, rvs, superb, dt-superb (or dt-sbN: DT on "
            "SB(N)'s labels), cql, iql, and Table 2's ablations superb-keep-original, "
            "superb-static, superb-undiscounted."
        ),
    ] = DEFAULT_METHODS,
    iterations: Annotated[
        str,
        typer.Option(
            help="SUPERB iteration counts, e.g. 1,2,3; 'auto' (or auto:M, at most M "
            "iterations) adds SB(auto), N chosen from the labels."
        ),
    ] = DEFAULT_ITERATIONS,
    seeds: Annotated[
        str, typer.Option(help="Training seeds: N (0..N-1) or START:STOP (START..STOP-1).")
    ] = DEFAULT_SEEDS,
    preset: Annotated[str, typer.Option(help=PRESET_HELP)] = DEFAULT_PRESET,
    config_file: Annotated[
        Path | None, typer.Option("--config", help="TOML/YAML/JSON file of config fields.")
    ] = None,
    overrides: Annotated[
        list[str] | None, typer.Option("--set", help="Override a field: qrn.epochs=3.")
    ] = None,
    data_size: Annotated[
        int | None, typer.Option(help="Transitions of a generated dataset.")
    ] = None,
    data_seed: Annotated[int, typer.Option(help="Seed of a generated dataset.")] = 0,
    episodes: Annotated[
        int | None, typer.Option(help="Evaluation episodes (quick: 20, else 100).")
    ] = None,
    eval_every: Annotated[int, typer.Option(help="Evaluate every N policy epochs.")] = 0,
    runs_dir: Annotated[Path, typer.Option(help="Where run directories go.")] = Path("runs"),
    resume: Annotated[Path | None, typer.Option(help="Continue a run directory.")] = None,
    quiet: Annotated[bool, typer.Option(help="No progress bars, warnings only.")] = False,
    log_level: Annotated[str, typer.Option(help="debug, info, warning, error.")] = "info",
    logger: Annotated[
        str,
        typer.Option(
            help="tensorboard (when tensorboardX is installed), or wandb: also Weights & "
            "Biases, offline unless WANDB_MODE says otherwise (pip install 'superb[wandb]')."
        ),
    ] = "tensorboard",
) -> None:
    """The main job: labels, policies and evaluation for every method and seed."""
    import time

    from superb.common.paths import check_folder
    from superb.pipeline.job import JobOptions, load_config_file, make_job
    from superb.pipeline.metrics import check_logger
    from superb.pipeline.results import auto_table, diagnostics_table, results_table
    from superb.pipeline.run import prepare_inputs, run_experiment
    from superb.pipeline.rundir import (
        check_unlocked,
        discard_unstarted,
        load_run_config,
        new_run_dir,
    )
    from superb.reporting.report import plot_all

    setup_logging(quiet, log_level)
    check_logger(logger)
    start = time.perf_counter()
    if resume is None:
        check_folder(runs_dir, "--runs-dir")  # before the data are made: refused at once
    if resume is not None:
        given = {
            "--dataset": dataset != DEMO_DATASET,
            "--methods": methods != DEFAULT_METHODS,
            "--iterations": iterations != DEFAULT_ITERATIONS,
            "--seeds": seeds != DEFAULT_SEEDS,
            "--preset": preset != DEFAULT_PRESET,
            "--config": config_file is not None,
            "--set": bool(overrides),
            "--data-size": data_size is not None,
            "--data-seed": data_seed != 0,
            "--episodes": episodes is not None,
            "--eval-every": eval_every != 0,
        }
        if extra := [name for name, is_given in given.items() if is_given]:
            raise SuperbError(
                f"--resume continues a run with the settings in its config.json; "
                f"leave out {', '.join(extra)} (or start a new run)"
            )
        plan, config = load_run_config(resume)
        check_unlocked(resume)  # before the data are read: a clear refusal, at once
        check_folder(resume, "--resume")
        run_dir = resume
        typer.echo(f"Resuming {run_dir}")
        inputs = prepare_inputs(plan, config, progress=not quiet)
    else:
        plan, config = make_job(
            JobOptions(
                dataset=dataset,
                methods=methods,
                iterations=iterations,
                seeds=parse_seeds(seeds),
                preset=preset,
                config_fields=load_config_file(config_file) if config_file else {},
                overrides=tuple(overrides or ()),
                data_size=data_size,
                data_seed=data_seed,
                episodes=episodes,
                eval_every=eval_every,
            )
        )
        # the run directory is made only once the inputs are valid: no empty folders
        inputs = prepare_inputs(plan, config, progress=not quiet)
        run_dir = new_run_dir(runs_dir, dataset)
        typer.echo(f"Run directory: {run_dir}")
    if preset.startswith("quick") and resume is None and episodes is None:
        typer.echo(f"Quick preset: {plan.eval_episodes} evaluation episodes per policy.")
    size_note = ""
    if plan.data_size is not None and resume is None:
        size_note = f" (generated at --data-size {plan.data_size:,}, data seed {plan.data_seed})"
    typer.echo(
        f"Dataset: {plan.dataset}, {inputs.data.num_steps:,} transitions in "
        f"{inputs.data.num_episodes:,} episodes{size_note}"
    )
    try:
        results = run_experiment(
            plan, config, run_dir, inputs=inputs, progress=not quiet, logger=logger
        )
    except BaseException:
        if resume is None:
            discard_unstarted(run_dir)  # cut before it started: no empty folder left
        raise
    plots = plot_all([run_dir], run_dir / "plots")
    typer.echo("")
    typer.echo(results_table([results]))
    typer.echo("")
    for extra in (auto_table(results), diagnostics_table(results)):
        if extra:
            typer.echo(extra)
            typer.echo("")
    for path in plots:
        typer.echo(f"plot: {path}")
    typer.echo(f"results: {run_dir / 'results.md'}, {run_dir / 'results.json'}")
    typer.echo(f"wall time: {time.perf_counter() - start:.0f} s")


def evaluate(
    run_dir: Annotated[Path, typer.Argument(help="A run directory (a sweep trial's too).")],
    columns: Annotated[
        str | None,
        typer.Option(help="Comma list of the run's trained columns (default: all of them)."),
    ] = None,
    seeds: Annotated[
        str | None,
        typer.Option(help="Which of the run's training seeds: N or START:STOP (default: all)."),
    ] = None,
    episodes: Annotated[
        int | None, typer.Option(min=1, help="Episodes per column and seed (default: the run's).")
    ] = None,
    overrides: Annotated[
        list[str] | None,
        typer.Option(
            "--set", help="targets.FIELD=VALUE or evaluation.FIELD=VALUE, e.g. targets.delta=5."
        ),
    ] = None,
    out: Annotated[Path | None, typer.Option(help="Also write the rows here (JSON).")] = None,
    quiet: Annotated[bool, typer.Option(help="No progress bars.")] = False,
) -> None:
    """A run's trained policies evaluated again (other targets, actions or episodes); nothing
    is retrained and the run directory is left as it was."""
    from superb.common import jsonio
    from superb.common.atomic import write_text
    from superb.common.paths import check_new_file
    from superb.pipeline.reevaluate import reevaluate, reevaluation_table

    setup_logging(True, "warning")
    if out is not None:
        check_new_file(out, "--out", suffixes=(".json",))
    result = reevaluate(
        run_dir,
        columns=selection("--columns", columns, "column"),
        seeds=None if seeds is None else list(parse_seeds(seeds)),
        episodes=episodes,
        overrides=overrides,
        progress=not quiet,
    )
    typer.echo(reevaluation_table(result))
    if out is not None:
        payload = {
            "run_dir": str(run_dir),
            "dataset": result.dataset,
            "overrides": list(result.overrides),
            "episodes": result.episodes,
            "rows": result.rows,
        }
        write_text(out, jsonio.dumps(payload, indent=1))
        typer.echo(f"rows: {out}")


def augment(
    source: Annotated[str, typer.Argument(help="Dataset name or file to augment.")],
    target: Annotated[Path, typer.Argument(help="Output .hdf5, .npz or Minari folder.")],
    iterations: Annotated[int, typer.Option(help="SUPERB iterations.")] = 1,
    preset: Annotated[str, typer.Option(help=PRESET_HELP)] = "quick",
    overrides: Annotated[list[str] | None, typer.Option("--set", help="qrn.epochs=3")] = None,
    size: Size = None,
    seed: Annotated[int, typer.Option(help="Seed of the return models.")] = 0,
    data_seed: Annotated[int, typer.Option(help="Seed of a generated dataset.")] = 0,
    quiet: Annotated[bool, typer.Option(help="No progress bars.")] = False,
) -> None:
    """Write the dataset again with SUPERB's augmented return-to-go labels added.

    Adds ``returns_to_go`` (the labels after the last iteration) and
    ``monte_carlo_returns`` per step, and the config as metadata, so that any
    return-conditioned agent (Decision Transformer and the like) can train on them.
    """
    from superb.common.paths import check_new_dataset
    from superb.pipeline.augment_tool import augment_dataset
    from superb.pipeline.checks import check_data_size, check_dataset_available

    if not 1 <= iterations <= 99:  # as superb run's --iterations
        raise SuperbError(f"--iterations must be a count in 1..99, got {iterations}")
    check_new_dataset(target, "", inputs=[Path(source).expanduser()])
    check_data_size(source, size, "--size")
    check_dataset_available(source, size, data_seed)
    summary = augment_dataset(
        source,
        target,
        iterations=iterations,
        preset=preset,
        overrides=list(overrides or []),
        size=size,
        data_seed=data_seed,
        seed=seed,
        progress=not quiet,
    )
    typer.echo(markdown_table(["", str(target)], [[k, v] for k, v in summary.items()]))
