"""Training the ant's low-level controller with SAC, OGBench's way (``superb data
train-controller ant``).

The task is :class:`superb.envs.ant_xy.AntDirectionEnv`; the learner is
:mod:`superb.agents.sac` with OGBench's settings (2 x 256, lr 1e-4, batch 256, gamma 0.99,
tau 0.005, target entropy -0.5 |A|), 400k environment steps of which the first 10k take
uniformly random actions, one update per environment step after them.

Updates run in chunks: ``chunk`` environment steps with the current policy, then ``chunk``
updates in one jitted scan on minibatches of the replay buffer. The policy acting in a chunk
is therefore up to ``chunk`` updates old (OGBench updates after every step); with the default
``chunk = 1000`` that is 0.25 % of the run, and it is what makes the updates run as one
compiled program.

Output folder::

    checkpoint.msgpack  SAC state, step counters, generator states, the env's physics state
    buffer.npz          the replay buffer so far
    log.jsonl           per chunk: step, mean diagnostics; per evaluation: direction speeds
    controller.msgpack  the final actor (what data collection loads)
    manifest.json       command, seed, steps, wall time, measured direction-following

A killed run continues from its last checkpoint with the same command (``resume``): the
policy, critics, optimiser states, buffer, generators and the env's physics state are restored.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import jax
import numpy as np
from flax import serialization

from superb.agents import sac
from superb.common.atomic import atomic_path, write_text
from superb.common.checkpoint import load_kind, save_checkpoint
from superb.common.checks import is_int
from superb.common.progress import progress_bar
from superb.data.generators.controller import CONTROLLER_KIND
from superb.envs.ant_xy import CONTROLLER_INPUT_DIM, AntDirectionEnv
from superb.errors import SuperbError

__all__ = [
    "ControllerPlan",
    "direction_speeds",
    "plot_training",
    "save_controller",
    "train_controller",
]

CHECKPOINT_KIND = "superb-sac-online-v2"  # v2: the env's own snapshot
EVAL_DIRECTIONS = 8


@dataclass(frozen=True)
class ControllerPlan:
    """How long and how often (the learner's settings are a :class:`SACConfig`)."""

    steps: int = 400_000
    seed_steps: int = 10_000
    chunk: int = 1000
    checkpoint_every: int = 20_000
    eval_every: int = 50_000
    eval_steps: int = 200
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("steps", "chunk", "checkpoint_every", "eval_every", "eval_steps"):
            if not is_int(getattr(self, name)) or getattr(self, name) < 1:
                raise SuperbError(f"controller {name} must be a positive integer")
        if not is_int(self.seed_steps) or not 0 <= self.seed_steps <= self.steps:
            raise SuperbError("controller seed_steps must be in 0..steps")
        if not is_int(self.seed) or self.seed < 0:
            raise SuperbError("controller seed must be an integer >= 0")


# ---------------------------------------------------------------------------- measuring
def direction_speeds(
    state: sac.TrainState, config: sac.SACConfig, steps: int, seed: int
) -> dict[str, Any]:
    """For 8 directions around the circle: the mean speed along the direction (xy
    displacement projected on it per second, mean actions) and whether the ant stayed
    upright for all ``steps`` steps."""
    speeds, upright = [], []
    for k in range(EVAL_DIRECTIONS):
        angle = 2 * np.pi * k / EVAL_DIRECTIONS
        direction = np.array([np.cos(angle), np.sin(angle)])
        env = AntDirectionEnv(seed=seed + k, fixed_direction=direction)
        obs = env.reset()
        start = env.physics.qpos[:2].copy()
        ok = True
        for _ in range(steps):
            obs, _, terminated, _, _ = env.step(sac.act(state, obs[None], config)[0])
            if terminated:
                ok = False
                break
        speeds.append(float((env.physics.qpos[:2] - start) @ direction / (steps * env.dt)))
        upright.append(ok)
        env.close()
    return {
        "speeds": speeds,
        "mean_speed": float(np.mean(speeds)),
        "min_speed": float(np.min(speeds)),
        "upright": upright,
    }


# ---------------------------------------------------------------------------- checkpoints
def _state_dict(state: sac.TrainState) -> Any:
    return state.replace(key=jax.random.key_data(state.key))


def _save(out: Path, run: dict[str, Any], state: sac.TrainState, env: AntDirectionEnv) -> None:
    with atomic_path(out / "buffer.npz") as tmp, tmp.open("wb") as handle:
        size = run["size"]
        np.savez(handle, **{k: v[:size] for k, v in run["buffer"].items()})
    meta = {
        "kind": CHECKPOINT_KIND,
        "step": run["step"],
        "size": run["size"],
        "rng": run["rng"].bit_generator.state,
        "env": env.snapshot(),
        "observation": run["obs"].tolist(),
        "settings": run["settings"],
    }
    save_checkpoint(out / "checkpoint.msgpack", _state_dict(state), meta)


def _restore(
    out: Path, settings: dict[str, Any], template: sac.TrainState, env: AntDirectionEnv
) -> tuple[dict[str, Any], sac.TrainState]:
    path = out / "checkpoint.msgpack"
    stored, meta = load_kind(path, CHECKPOINT_KIND)
    if meta.get("settings") != settings:
        changed = sorted(
            f"{part}.{key}"
            for part in ("plan", "sac")
            for key in settings[part]
            if (meta.get("settings") or {}).get(part, {}).get(key) != settings[part][key]
        )
        raise SuperbError(
            f"{path}: holds a run with other settings ({', '.join(changed) or 'unknown'}); "
            "continue it with the same options, or train into another --out"
        )
    state = serialization.from_state_dict(_state_dict(template), stored)
    state = state.replace(key=jax.random.wrap_key_data(np.asarray(state.key)))
    with np.load(out / "buffer.npz") as saved:
        arrays = {k: saved[k] for k in saved.files}
    rng = np.random.default_rng()
    rng.bit_generator.state = meta["rng"]
    env.restore(meta["env"])
    return {
        "step": meta["step"],
        "size": meta["size"],
        "rng": rng,
        "obs": np.asarray(meta["observation"], np.float32),
        "loaded": arrays,
    }, state


def save_controller(path: Path, state: sac.TrainState, config: sac.SACConfig) -> None:
    """The actor alone, as :class:`superb.data.generators.controller.Controller` reads it."""
    save_checkpoint(
        path,
        {"actor": state.actor},
        {"kind": CONTROLLER_KIND, "config": config.to_json(), "obs_dim": state.obs_dim},
    )


# ---------------------------------------------------------------------------- training
def _empty_buffer(capacity: int, act_dim: int) -> dict[str, np.ndarray]:
    obs = (capacity, CONTROLLER_INPUT_DIM)
    return {
        "observations": np.zeros(obs, np.float32),
        "actions": np.zeros((capacity, act_dim), np.float32),
        "rewards": np.zeros(capacity, np.float32),
        "masks": np.zeros(capacity, np.float32),
        "next_observations": np.zeros(obs, np.float32),
    }


def _log(out: Path, record: dict[str, Any]) -> None:
    with (out / "log.jsonl").open("a") as handle:
        handle.write(json.dumps(record, sort_keys=True) + "\n")


def train_controller(
    out: Path,
    plan: ControllerPlan,
    config: sac.SACConfig | None = None,
    *,
    command: str = "",
    progress: bool = True,
) -> dict[str, Any]:
    """Train (or continue) the ant controller in ``out``; the manifest."""
    config = config or sac.SACConfig()
    out.mkdir(parents=True, exist_ok=True)
    env = AntDirectionEnv(seed=plan.seed)
    state = sac.create(config, CONTROLLER_INPUT_DIM, env.action_dim, plan.seed)
    # JSON round trip: the settings compare equal to what a checkpoint stored
    settings = json.loads(json.dumps({"plan": asdict(plan), "sac": config.to_json()}))
    run: dict[str, Any] = {
        "buffer": _empty_buffer(plan.steps, env.action_dim),
        "settings": settings,
    }
    start = time.perf_counter()
    previous_wall = 0.0
    if (out / "checkpoint.msgpack").exists():
        restored, state = _restore(out, run["settings"], state, env)
        for key, values in restored.pop("loaded").items():
            run["buffer"][key][: len(values)] = values
        run.update(restored)
        manifest_path = out / "progress.json"
        if manifest_path.exists():
            previous_wall = json.loads(manifest_path.read_text())["wall_seconds"]
    else:
        (out / "log.jsonl").unlink(missing_ok=True)
        run.update(step=0, size=0, rng=np.random.default_rng(plan.seed), obs=env.reset())
    key = jax.random.fold_in(jax.random.key(plan.seed), 7)
    bar = None
    if progress:
        bar = progress_bar(
            total=plan.steps, initial=run["step"], desc="ant controller", unit="step"
        )
    buffer = run["buffer"]
    while run["step"] < plan.steps:
        for _ in range(min(plan.chunk, plan.steps - run["step"])):
            t, obs = run["step"], run["obs"]
            if t < plan.seed_steps:
                action = run["rng"].uniform(-1.0, 1.0, env.action_dim).astype(np.float32)
            else:
                action = sac.sample_actions(state, obs[None], config, jax.random.fold_in(key, t))[0]
            next_obs, reward, terminated, truncated, _ = env.step(action)
            i = run["size"]
            buffer["observations"][i] = obs
            buffer["actions"][i] = action
            buffer["rewards"][i] = reward
            buffer["masks"][i] = 0.0 if terminated else 1.0
            buffer["next_observations"][i] = next_obs
            run["size"] += 1
            run["step"] += 1
            run["obs"] = env.reset() if terminated or truncated else next_obs
        if bar is not None:
            bar.update(plan.chunk)
        step = run["step"]
        if step > plan.seed_steps:
            updates = min(plan.chunk, step - plan.seed_steps)
            state, history = sac.train_offline(
                state,
                buffer,
                config,
                updates,
                seed=plan.seed * 1_000_003 + step,
                chunk=plan.chunk,
                size=run["size"],
            )
            _log(out, {"kind": "train", "step": step, **history[-1]})
        if step % plan.eval_every == 0 or step == plan.steps:
            measured = direction_speeds(state, config, plan.eval_steps, seed=10_000 + plan.seed)
            _log(out, {"kind": "eval", "step": step, **measured})
        if step % plan.checkpoint_every == 0 or step == plan.steps:
            _save(out, run, state, env)
            wall = previous_wall + time.perf_counter() - start
            write_text(out / "progress.json", json.dumps({"step": step, "wall_seconds": wall}))
    if bar is not None:
        bar.close()
    wall = previous_wall + time.perf_counter() - start
    measured = direction_speeds(state, config, plan.eval_steps, seed=20_000 + plan.seed)
    save_controller(out / "controller.msgpack", state, config)
    manifest = {
        "command": command,
        "seed": plan.seed,
        "plan": asdict(plan),
        "sac": config.to_json(),
        "environment_steps": plan.steps,
        "updates": max(0, plan.steps - plan.seed_steps),
        "wall_seconds": round(wall, 1),
        "direction_following": measured,
    }
    write_text(out / "manifest.json", json.dumps(manifest, indent=1, sort_keys=True))
    plot_training(out / "log.jsonl", out / "curve.png")
    env.close()
    return manifest


def plot_training(log_path: Path, png: Path) -> Path:
    """The training curve: direction-following speed at each evaluation (mean and least of
    the 8 directions) and the critic loss and temperature per chunk."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    records = [json.loads(line) for line in log_path.read_text().splitlines() if line.strip()]
    evals = [r for r in records if r["kind"] == "eval"]
    train = [r for r in records if r["kind"] == "train"]
    fig, (left, right) = plt.subplots(1, 2, figsize=(11, 4))
    steps = [r["step"] / 1000 for r in evals]
    left.plot(steps, [r["mean_speed"] for r in evals], marker="o", label="mean of 8 directions")
    left.plot(steps, [r["min_speed"] for r in evals], marker="o", label="least of 8")
    left.set_xlabel("environment steps (thousands)")
    left.set_ylabel("speed along the direction (units/s)")
    left.grid(alpha=0.3)
    left.legend()
    x = [r["step"] / 1000 for r in train]
    right.plot(x, [r["critic_loss"] for r in train], label="critic loss", lw=0.8)
    right.set_yscale("log")
    right.set_xlabel("environment steps (thousands)")
    twin = right.twinx()
    twin.plot(x, [r["alpha"] for r in train], color="tab:red", label="temperature", lw=0.8)
    twin.set_yscale("log")
    right.set_ylabel("critic loss")
    twin.set_ylabel("temperature alpha", color="tab:red")
    fig.suptitle("The ant controller: SAC on direction following")
    fig.tight_layout()
    with atomic_path(png) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return png
