"""``superb data``: list, make, inspect and convert datasets; train and export the behaviour
policies the generators read."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from superb.cli.shared import JsonFlag, Seed, Size, command_line, emit_json
from superb.common.tables import markdown_table
from superb.data import Trajectories
from superb.errors import SuperbError
from superb.pipeline.job import default_size

__all__ = ["app"]

app = typer.Typer(help="Datasets: list, make, inspect and convert.", no_args_is_help=True)


@app.command("list")
def data_list() -> None:
    """Every dataset name this project generates, and whether it is cached here."""
    from superb.envs import registry

    rows = []
    for name in registry.dataset_names():
        spec = registry.resolve(name)
        cached = sorted(
            p.name
            for p in (registry.cache_dir() / "generated").glob(f"{spec.base_name or name}-n*")
        )
        rows.append(
            [
                name,
                spec.description,
                _size_cell(spec),
                ", ".join(cached) if cached else "not generated",
            ]
        )
    typer.echo(
        markdown_table(
            ["name", "what", "default size (paper presets)", "cached (size, seed)"], rows
        )
    )
    typer.echo(
        "\nDefault size: what `superb run` generates without --data-size under the quick "
        "presets (quick for the point mazes, quick-gym for the Gym policy sets; in brackets "
        "under the paper presets, where they differ).\n"
        f"Cache: {registry.cache_dir()} (set SUPERB_DATA to move it). Also readable: D4RL "
        "files as $SUPERB_DATA/d4rl/NAME.hdf5 or in D4RL's own folder ($D4RL_DATASET_DIR, "
        "default ~/.d4rl/datasets), OGBench files in ~/.ogbench/data, Minari ids "
        "under $MINARI_DATASETS_PATH, and any .hdf5/.npz path or Minari folder."
    )


def _size_cell(spec: Any) -> str:
    """A generated dataset's default sizes for `data list`: the quick presets' and, where it
    differs, the paper presets' (a medium-replay set is its SAC run's buffer, whatever the
    size: the size is only a cap)."""
    if spec.generator == "gym_replay":
        return "the SAC run's buffer up to its medium policy"
    quick = (
        default_size(spec.name, "quick")
        or default_size(spec.name, "quick-gym")
        or spec.default_size
    )
    return f"{quick:,}" + (f" ({spec.default_size:,})" if quick != spec.default_size else "")


@app.command("make")
def data_make(name: str, size: Size = None, seed: Seed = 0) -> None:
    """Generate a dataset into the cache (reused when the same name, size and seed exist)."""
    import time

    from superb.envs import datasets, registry
    from superb.pipeline.checks import check_data_size, check_dataset_available

    spec = registry.resolve(name)
    size = size or spec.default_size
    path = registry.cache_path(spec, size, seed)  # a dataset read from disk: refused here
    check_data_size(name, size, "--size")
    check_dataset_available(name, size, seed)
    existed = path.exists()
    start = time.perf_counter()
    datasets.generate(spec, size, seed)
    seconds = time.perf_counter() - start
    from superb.data.io import read_dataset

    raw = read_dataset(path)
    if existed:
        typer.echo(f"{name}: reused {path}")
    else:
        rate = raw.num_steps / seconds if seconds > 0 else float("inf")
        typer.echo(f"{name}: generated {path} in {seconds:.1f} s ({rate:,.0f} transitions/s)")
    lengths = np.unique(raw.episode_lengths)
    each = f" of {lengths[0]} steps" if lengths.size == 1 else ""
    typer.echo(f"{raw.num_episodes} episodes{each}, {raw.num_steps} transitions")
    if spec.task is not None:
        data, _ = datasets.load(name, size=size, seed=seed)
        typer.echo(
            f"task {spec.task}: {data.metadata['rewarded_steps']} rewarded (success) steps, "
            f"terminal; {data.num_episodes} episodes once split there"
        )


def _dataset_summary(data: Trajectories) -> list[list[object]]:
    rewards = np.asarray(data.rewards, dtype=np.float64)
    starts = data.episode_starts[:-1]
    episode_returns = np.add.reduceat(rewards, starts)
    lengths = data.episode_lengths
    distinct = np.unique(rewards)
    rewarded = rewards > rewards.min()
    rows: list[list[object]] = [
        ["episodes", data.num_episodes],
        ["transitions", data.num_steps],
        [
            "episode length (min / mean / max)",
            f"{lengths.min()} / {lengths.mean():.1f} / {lengths.max()}",
        ],
        [
            "terminal / timeout episode ends",
            f"{int(data.terminals.sum())} / {int(data.timeouts.sum())}",
        ],
        ["observation shape", str(data.observations.shape[1:])],
        ["action shape", str(data.actions.shape[1:])],
        [
            "episode return (min / mean / max)",
            " / ".join(f"{f(episode_returns):.4g}" for f in (np.min, np.mean, np.max)),
        ],
        [
            "reward (min / mean / max)",
            f"{rewards.min():.4g} / {rewards.mean():.4g} / {rewards.max():.4g}",
        ],
        [
            "distinct reward values",
            ", ".join(f"{v:g}" for v in distinct) if distinct.size <= 5 else distinct.size,
        ],
        [
            "rewarded steps (reward above its minimum)",
            f"{int(rewarded.sum())} ({100 * rewarded.mean():.2f}%)",
        ],
        ["boundaries added (unflagged resets)", data.metadata.get("boundaries_added", 0)],
    ]
    repair = data.metadata.get("boundary_repair")
    if repair is not None:
        rows.append(["reset detection", _reset_rule(str(repair))])
    for key in ("format", "source", "dataset", "seed", "task_goal_xy", "goal_tolerance"):
        if key in data.metadata:
            rows.append([key, data.metadata[key]])
    if data.extras:
        rows.append(["extras", ", ".join(sorted(data.extras))])
    rows += _file_metadata_rows(data.metadata.get("file_metadata"))
    return rows


MAX_METADATA_ROWS = 40


def _reset_rule(rule: str) -> str:
    """How a reader found the resets that no flag marks (``metadata['boundary_repair']``)."""
    from superb.data.d4rl_hdf5 import ANTMAZE_RESET_DISTANCE

    return {
        "next_observations": "next_observations differs from the next step's observations",
        "antmaze_xy": f"AntMaze: the ant's xy jumps more than {ANTMAZE_RESET_DISTANCE:g} in a step",
        "none": "none (terminals and timeouts only)",
    }.get(rule, rule)


def _file_metadata_rows(file_metadata: object) -> list[list[object]]:
    """One row per entry of a file's metadata (D4RL's ``metadata/`` group): scalars as they
    are, arrays as dtype and shape."""
    if not isinstance(file_metadata, dict):
        return []
    rows: list[list[object]] = []
    for key, value in list(file_metadata.items())[:MAX_METADATA_ROWS]:
        if isinstance(value, dict) and "shape" in value:
            value = f"{value.get('dtype', '?')} array {tuple(value['shape'])}"
        rows.append([str(key), value])
    if len(file_metadata) > MAX_METADATA_ROWS:
        rows.append(["file metadata", f"{len(file_metadata) - MAX_METADATA_ROWS} more entries"])
    return rows


@app.command("info")
def data_info(
    name_or_path: str, size: Size = None, seed: Seed = 0, as_json: JsonFlag = False
) -> None:
    """Episodes, transitions, returns, reward sparsity and boundary repairs of a dataset."""
    from superb.envs import datasets
    from superb.pipeline.checks import check_data_size, check_dataset_available

    check_data_size(name_or_path, size, "--size")
    check_dataset_available(name_or_path, size, seed)
    data, _ = datasets.load(name_or_path, size=size, seed=seed, progress=not as_json)
    rows = _dataset_summary(data)
    if as_json:
        emit_json({str(k): (v if isinstance(v, (int, float, list)) else str(v)) for k, v in rows})
        return
    typer.echo(markdown_table(["", name_or_path], rows))


@app.command("convert")
def data_convert(
    source: Annotated[str, typer.Argument(help="Dataset name or file/folder to read.")],
    target: Annotated[
        Path, typer.Argument(help="Output: .hdf5 (D4RL), .npz (OGBench) or a folder (Minari).")
    ],
    size: Size = None,
    seed: Seed = 0,
) -> None:
    """Convert between D4RL HDF5, OGBench npz and Minari (written atomically)."""
    from superb.common.paths import check_new_dataset
    from superb.data.io import format_for_path, write_dataset
    from superb.envs import datasets
    from superb.pipeline.checks import check_data_size, check_dataset_available

    check_new_dataset(target, "", inputs=[Path(source).expanduser()])
    check_data_size(source, size, "--size")
    check_dataset_available(source, size, seed)
    data, spec = datasets.load(source, size=size, seed=seed)
    env = _minari_env(spec) if format_for_path(target) == "minari" else None
    try:
        fmt = write_dataset(target, data, env=env)
    finally:
        if env is not None:
            env.close()
    note = f", evaluation env {env.spec.id}" if env is not None else ""
    typer.echo(
        f"wrote {target} ({fmt}, {data.num_episodes} episodes, {data.num_steps} transitions{note})"
    )


def _minari_env(spec: object) -> object | None:
    """The evaluation env to record in a Minari dataset: one the registry builds with plain
    ``gymnasium.make`` (so Minari can rebuild it from its spec); None otherwise."""
    from superb.envs.make import make_env

    env_spec = getattr(spec, "env", None)
    if env_spec is None or env_spec.builder != "gymnasium":
        return None
    return make_env(spec)


@app.command("train-controller")
def data_train_controller(
    body: Annotated[str, typer.Argument(help="Which controller: ant.")],
    out: Annotated[Path, typer.Option(help="Output folder (continues a run found there).")] = Path(
        "runs/controller-ant"
    ),
    steps: Annotated[int, typer.Option(help="Environment steps (OGBench: 400k).")] = 400_000,
    seed: Annotated[int, typer.Option(help="Seed of the SAC run.")] = 0,
    quiet: Annotated[bool, typer.Option(help="No progress bar.")] = False,
) -> None:
    """Train a low-level controller with SAC on its direction-following task (OGBench's
    procedure); writes controller.msgpack and manifest.json, checkpoints as it goes."""
    from superb.behaviour.controller import train_controller
    from superb.behaviour.online_sac import OnlinePlan
    from superb.common.paths import check_folder

    if body != "ant":
        raise SuperbError(f"unknown controller '{body}' (choose from: ant)")
    check_folder(out, "--out")
    plan = OnlinePlan(
        steps=steps,
        seed_steps=min(10_000, steps),
        checkpoint_every=min(20_000, steps),
        eval_every=min(50_000, steps),
        seed=seed,
    )
    command = command_line()
    manifest = train_controller(out, plan, command=command, progress=not quiet)
    speed = manifest["direction_following"]
    typer.echo(
        f"{out / 'controller.msgpack'}: {manifest['environment_steps']:,} steps in "
        f"{manifest['wall_seconds']:.0f} s; speed along 8 directions: mean "
        f"{speed['mean_speed']:.2f}, least {speed['min_speed']:.2f}; upright "
        f"{sum(speed['upright'])}/{len(speed['upright'])}"
    )


@app.command("train-behaviour")
def data_train_behaviour(
    env: Annotated[str, typer.Argument(help="Which Gym env: hopper, halfcheetah, walker2d.")],
    out: Annotated[
        Path | None,
        typer.Option(
            help="Output folder (continues a run found there); default "
            "$SUPERB_DATA/behaviour/ENV-seedS, where ENV-medium-replay reads it."
        ),
    ] = None,
    steps: Annotated[
        int, typer.Option(help="Environment steps (a run continues with more than it began with).")
    ] = 1_000_000,
    seed: Annotated[int, typer.Option(help="Seed of the SAC run.")] = 0,
    medium_score: Annotated[
        float | None,
        typer.Option(
            help="D4RL score (sampled actions) that makes the medium policy; default: the mean "
            "of D4RL's own ENV-medium-v2 file (hopper 44.3, halfcheetah 40.7, walker2d 62.1)."
        ),
    ] = None,
    until_medium: Annotated[
        bool,
        typer.Option(
            "--until-medium",
            help="Stop once the medium policy is found (enough for ENV-medium-replay); the "
            "same command without it continues to the expert.",
        ),
    ] = False,
    quiet: Annotated[bool, typer.Option(help="No progress bar.")] = False,
) -> None:
    """Train a Gym behaviour policy with SAC by D4RL's procedure: the medium policy (the first
    at medium-score) and its replay buffer, then the expert; checkpoints as it goes."""
    from superb.behaviour.medium_expert import behaviour_plan, train_behaviour
    from superb.common.paths import check_folder
    from superb.data.generators.locomotion import ENVS
    from superb.envs.registry import behaviour_run_dir

    if env not in ENVS:
        raise SuperbError(f"unknown Gym env '{env}' (choose from: {', '.join(ENVS)})")
    if medium_score is not None and not 0.0 < medium_score < 100.0:
        raise SuperbError(f"--medium-score must be in (0, 100), got {medium_score}")
    out = out or behaviour_run_dir(env, seed)
    check_folder(out, "--out")
    command = command_line()
    manifest = train_behaviour(
        out,
        env,
        behaviour_plan(steps, seed),
        medium_score=medium_score,
        until_medium=until_medium,
        command=command,
        progress=not quiet,
    )
    medium = manifest["medium"]
    found = (
        f"medium policy at step {medium['step']:,} (score {medium['score_sampled']:.1f})"
        if medium
        else "no policy reached the medium score yet"
    )
    final = manifest["final"] or {}
    typer.echo(
        f"{out}: {manifest['environment_steps']:,} steps in {manifest['wall_seconds']:.0f} s; "
        f"{found}; final score {final.get('score_sampled', float('nan')):.1f} (sampled), "
        f"{final.get('score_mean_action', float('nan')):.1f} (mean action)"
        + (
            "; stopped at the medium policy (--until-medium)"
            if manifest["stopped_at_medium"]
            else ""
        )
    )


def export_command(run: Path, level: str, to: Path | None, episodes: int, *, assets: Path) -> str:
    """The export as a command another machine can run, for the shipped manifest: the run
    folder as ``$SUPERB_DATA/...`` when it lies in the data folder, no ``--to`` when it is
    the package's assets (the default), never this machine's absolute paths there."""
    from superb.envs.registry import portable_path

    where = portable_path(run)
    parts = ["superb data export-behaviour", where, f"--level {level}", f"--episodes {episodes}"]
    if to is not None and to.resolve() != assets.resolve():
        parts.append(f"--to {to}")
    return " ".join(parts)


@app.command("export-behaviour")
def data_export_behaviour(
    run: Annotated[Path, typer.Argument(help="A train-behaviour output folder.")],
    level: Annotated[str, typer.Option(help="medium or expert.")] = "medium",
    to: Annotated[
        Path | None,
        typer.Option(
            help="Folder to write to; default: the package's assets, which "
            "ENV-medium and ENV-expert read."
        ),
    ] = None,
    episodes: Annotated[int, typer.Option(help="Episodes to measure it on.")] = 20,
) -> None:
    """Copy a trained behaviour policy with a manifest (training command, step, wall time,
    its D4RL score measured anew)."""
    from superb.behaviour.medium_expert import export_policy
    from superb.common.paths import check_folder
    from superb.data.generators.gym_policy import ASSETS, LEVELS

    if level not in LEVELS:
        raise SuperbError(f"--level must be one of {', '.join(LEVELS)}, got '{level}'")
    if episodes < 1:
        raise SuperbError(f"--episodes must be a positive integer, got {episodes}")
    check_folder(to or ASSETS, "--to")
    command = export_command(run, level, to, episodes, assets=ASSETS)
    manifest = export_policy(run, level, to or ASSETS, episodes=episodes, command=command)
    measured = manifest["measured"]
    typer.echo(
        f"{manifest['env']}-{level}: step {manifest['step']:,}; D4RL score "
        f"{measured['score_sampled']:.1f} (sampled actions), "
        f"{measured['score_mean_action']:.1f} (mean action) over {episodes} episodes"
    )
