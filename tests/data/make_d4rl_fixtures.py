"""Regenerate the D4RL v2 layout fixtures in ``d4rl/``: ``python tests/data/make_d4rl_fixtures.py``.

Two small files with the keys, dtypes and shapes of the real D4RL v2 files, and
``d4rl/EXPECTED.json`` holding the facts each was built with (steps, episode boundaries, the
planted unflagged reset, the file metadata), which the tests compare the readers against.
Fixed seeds: regenerating writes byte-identical files.

``hopper-medium-v2.hdf5`` (200 steps) follows ``scripts/generation/mujoco/collect_data.py``
as rewritten by ``fix_qpos_qvel.py`` (the v2 files): float32 ``observations`` (11),
``next_observations``, ``actions`` (3), ``rewards`` and ``infos/action_log_probs``; bool
``terminals`` and ``timeouts``; float64 ``infos/qpos`` (6) and ``infos/qvel`` (6) (the fix
script stores the simulator's float64 state), aligned with ``observations`` (hopper's
observation is ``qpos[1:]`` then ``qvel``); and the ``metadata/`` group: ``algorithm`` (bytes
``SAC``), ``iteration`` (int32 scalar), ``policy/nonlinearity``, ``policy/output_distribution``
(bytes) and the eight weight arrays of ``get_policy_wts`` (hidden width 8 here, 256 in D4RL).
Episodes end in a terminal (the hopper fell), a timeout at ``t == max_path`` (60 here, 1000 in
D4RL), or, for the last one, where the file ends (``num_data`` cut it).

``antmaze-umaze-v2.hdf5`` (400 steps) follows ``scripts/generation/generate_ant_maze_datasets.py``
and ``relabel_antmaze_rewards.py``: float32 ``observations`` (29: qpos[:15] then qvel[:14],
xy first), ``actions`` (8), ``infos/goal`` (2), ``infos/qpos`` (15) and ``infos/qvel`` (14),
the last two recorded after each step (``infos/qpos[i]`` is the state of
``observations[i + 1]``); bool ``timeouts`` where ``ts >= max_episode_steps`` (120 here, 1000 in
D4RL: episodes of 121 steps); float64 ``rewards`` and ``terminals`` (the relabel script
concatenates its float32 labels with an int64 zero), 1 where ``observations[i + 1]`` is within
0.5 of the goal; no ``next_observations``. Episode 1 holds one reset that no flag marks (as
AntMaze v0's out-of-sync timeouts did): after step ``RESET_STEP`` the ant is back at the
start, with the episode's timeout still at its end. Episode 2 reaches the goal.
"""

from __future__ import annotations

import itertools
import json
import sys
from pathlib import Path

import h5py
import numpy as np

OUT = Path(__file__).parent / "d4rl"

# ----------------------------------------------------------------------------- hopper
HOPPER_STEPS = 200
HOPPER_MAX_PATH = 60
# (length, how it ends): the last episode is cut by the end of the file.
HOPPER_EPISODES = ((44, "terminal"), (60, "timeout"), (51, "terminal"), (45, "cut"))
HOPPER_DT = 0.008  # hopper.xml timestep 0.002 x frame_skip 4
HIDDEN = 8
HOPPER_METADATA_SCALARS = {
    "metadata/algorithm": "SAC",
    "metadata/iteration": 500,
    "metadata/policy/nonlinearity": "relu",
    "metadata/policy/output_distribution": "tanh_gaussian",
}
HOPPER_POLICY_SHAPES = {  # get_policy_wts: torch Linear weights are (out, in)
    "metadata/policy/fc0/weight": (HIDDEN, 11),
    "metadata/policy/fc0/bias": (HIDDEN,),
    "metadata/policy/fc1/weight": (HIDDEN, HIDDEN),
    "metadata/policy/fc1/bias": (HIDDEN,),
    "metadata/policy/last_fc/weight": (3, HIDDEN),
    "metadata/policy/last_fc/bias": (3,),
    "metadata/policy/last_fc_log_std/weight": (3, HIDDEN),
    "metadata/policy/last_fc_log_std/bias": (3,),
}


def hopper_arrays() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(20210702)
    obs, nxt, qpos_rows, qvel_rows, actions, rewards, logp = [], [], [], [], [], [], []
    terminals, timeouts = [], []
    for length, end in HOPPER_EPISODES:
        qpos = np.array([0.0, 1.25, 0.0, 0.0, 0.0, 0.0]) + rng.uniform(-5e-3, 5e-3, 6)
        qvel = rng.uniform(-5e-3, 5e-3, 6)
        for t in range(length):
            action = np.clip(rng.normal(0.0, 0.5, 3), -1.0, 1.0)
            qvel_next = 0.9 * qvel + rng.normal(0.0, 0.3, 6)
            qvel_next[0] = 0.9 * qvel[0] + 0.3 + rng.normal(0.0, 0.1)  # moves forward
            qpos_next = qpos + HOPPER_DT * qvel_next
            if end == "terminal" and t == length - 1:
                qpos_next[1] = 0.65  # fell: height below hopper's 0.7
            qpos_rows.append(qpos.copy())
            qvel_rows.append(qvel.copy())
            obs.append(np.concatenate([qpos[1:], np.clip(qvel, -10, 10)]))
            nxt.append(np.concatenate([qpos_next[1:], np.clip(qvel_next, -10, 10)]))
            actions.append(action)
            rewards.append((qpos_next[0] - qpos[0]) / HOPPER_DT + 1.0 - 1e-3 * action @ action)
            logp.append(-0.5 * float(action @ action) - 1.5 * np.log(2 * np.pi * 0.25))
            terminals.append(end == "terminal" and t == length - 1)
            timeouts.append(end == "timeout" and t == length - 1)
            qpos, qvel = qpos_next, qvel_next
    assert len(obs) == HOPPER_STEPS
    assert all(n <= HOPPER_MAX_PATH for n, _ in HOPPER_EPISODES)
    return {
        "observations": np.array(obs, dtype=np.float32),
        "next_observations": np.array(nxt, dtype=np.float32),
        "actions": np.array(actions, dtype=np.float32),
        "rewards": np.array(rewards, dtype=np.float32),
        "terminals": np.array(terminals, dtype=bool),
        "timeouts": np.array(timeouts, dtype=bool),
        "infos/action_log_probs": np.array(logp, dtype=np.float32),
        "infos/qpos": np.array(qpos_rows, dtype=np.float64),
        "infos/qvel": np.array(qvel_rows, dtype=np.float64),
    }


def write_hopper(path: Path) -> dict[str, object]:
    arrays = hopper_arrays()
    rng = np.random.default_rng(7)
    with h5py.File(path, "w") as handle:
        # fix_qpos_qvel.py rewrites every key in get_keys order (sorted), gzip-compressed;
        # the scalars it cannot slice are copied as they are.
        for key in sorted(arrays):
            handle.create_dataset(key, data=arrays[key], compression="gzip")
        handle["metadata/algorithm"] = np.bytes_("SAC")
        handle["metadata/iteration"] = np.array([500], dtype=np.int32)[0]
        handle["metadata/policy/nonlinearity"] = np.bytes_("relu")
        handle["metadata/policy/output_distribution"] = np.bytes_("tanh_gaussian")
        for key, shape in HOPPER_POLICY_SHAPES.items():
            weights = rng.normal(0.0, 0.1, shape).astype(np.float32)
            handle.create_dataset(key, data=weights, compression="gzip")
    ends = [int(e) for e in np.cumsum([n for n, _ in HOPPER_EPISODES])]
    last = {
        kind: [e - 1 for e, (_, k) in zip(ends, HOPPER_EPISODES, strict=True) if k == kind]
        for kind in ("terminal", "timeout")
    }
    return {
        "steps": HOPPER_STEPS,
        "observation_dim": 11,
        "action_dim": 3,
        "episode_starts": [0, *ends],
        "terminal_steps": last["terminal"],
        "timeout_steps": last["timeout"],
        "boundaries_added": 0,
        "extras": ["infos/action_log_probs", "infos/qpos", "infos/qvel"],
        "metadata_scalars": HOPPER_METADATA_SCALARS,
        "metadata_arrays": {key: list(shape) for key, shape in HOPPER_POLICY_SHAPES.items()},
        "dtypes": {key: str(value.dtype) for key, value in arrays.items()},
    }


# ----------------------------------------------------------------------------- antmaze
ANT_STEPS = 400
ANT_MAX_EPISODE_STEPS = 120  # timeout when ts >= this: episodes of 121 steps
RESET_STEP = 170  # after this step the ant is back at the start; no flag says so
ANT_DT = 0.1  # ant.xml timestep 0.02 x frame_skip 5
ANT_INIT_QPOS = np.array([0.0, 0.0, 0.55, 1, 0, 0, 0, 0, 1, 0, -1, 0, -1, 0, 1], dtype=np.float64)
UMAZE_PATH = np.array([[0.0, 0.0], [8.0, 0.0], [8.0, 8.0], [0.0, 8.0]])  # start to goal cell
GOAL = np.array([0.0, 8.0])  # the goal of the relabelled rewards
GOAL_RADIUS = 0.5  # relabel_antmaze_rewards.py: sparse reward within 0.5 of the goal
# Per flagged episode: the speed (units per step) along the U; episode 2 reaches the goal.
ANT_SPEEDS = (0.16, 0.15, 0.22, 0.12)


def _along(path: np.ndarray, distance: float) -> np.ndarray:
    """The point ``distance`` along a polyline (clamped at its end)."""
    for a, b in itertools.pairwise(path):
        length = float(np.linalg.norm(b - a))
        if distance <= length:
            return a + (b - a) * distance / length
        distance -= length
    return path[-1].copy()


def _ant_trajectory(
    rng: np.random.Generator, steps: int, speed: float
) -> tuple[np.ndarray, np.ndarray]:
    """qpos (steps + 1, 15) and qvel (steps + 1, 14) of one recorded trajectory: a reset
    (init_qpos + U(-0.1, 0.1), qvel ~ N(0, 0.1)) then a gait moving along the U."""
    qpos = np.zeros((steps + 1, 15))
    qvel = np.zeros((steps + 1, 14))
    qpos[0] = ANT_INIT_QPOS + rng.uniform(-0.1, 0.1, 15)
    qpos[0, 3:7] /= np.linalg.norm(qpos[0, 3:7])
    start = qpos[0, :2].copy()
    phase = rng.uniform(0, 2 * np.pi)
    travelled = 0.0
    for t in range(1, steps + 1):
        travelled += speed * (1.0 + 0.2 * np.sin(0.3 * t))
        target = _along(UMAZE_PATH, travelled) + start
        qpos[t, :2] = target + rng.normal(0.0, 0.01, 2)
        qpos[t, 2] = 0.55 + 0.05 * np.sin(0.8 * t + phase)
        yaw = 0.3 * np.sin(0.05 * t + phase)
        qpos[t, 3:7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        gait = np.sin(1.2 * t + phase + np.arange(8) * np.pi / 2)
        qpos[t, 7:15] = ANT_INIT_QPOS[7:15] + 0.4 * gait
        qvel[t - 1, :2] = (qpos[t, :2] - qpos[t - 1, :2]) / ANT_DT
        qvel[t - 1, 2] = (qpos[t, 2] - qpos[t - 1, 2]) / ANT_DT
        qvel[t - 1, 3:6] = rng.normal(0.0, 0.2, 3)
        qvel[t - 1, 6:14] = (qpos[t, 7:15] - qpos[t - 1, 7:15]) / ANT_DT
    qvel[steps] = qvel[steps - 1]
    return qpos, qvel


def antmaze_arrays() -> tuple[dict[str, np.ndarray], dict[str, object]]:
    rng = np.random.default_rng(20211105)
    length = ANT_MAX_EPISODE_STEPS + 1
    starts = list(range(0, ANT_STEPS, length))  # 0, 121, 242, 363: flagged episodes
    obs, goal, infos_qpos, infos_qvel, timeouts = [], [], [], [], []
    recorded = []  # (first step, steps) of every trajectory as simulated
    for e, first in enumerate(starts):
        steps = min(length, ANT_STEPS - first)
        # Episode 1 resets without a flag after RESET_STEP: two simulated trajectories.
        cut = RESET_STEP + 1 - first if first <= RESET_STEP < first + steps - 1 else steps
        pieces = [(first, cut), (first + cut, steps - cut)] if cut < steps else [(first, steps)]
        episode_goal = GOAL + rng.uniform(0.0, 0.5, 2)  # goal_sampler's noise
        for piece_first, piece_steps in pieces:
            recorded.append((piece_first, piece_steps))
            qpos, qvel = _ant_trajectory(rng, piece_steps, ANT_SPEEDS[e])
            obs.append(np.concatenate([qpos[:-1, :15], qvel[:-1, :14]], axis=1))
            infos_qpos.append(qpos[1:])  # recorded after the step: the successor's state
            infos_qvel.append(qvel[1:])
            goal.append(np.repeat(episode_goal[None], piece_steps, axis=0))
        flags = np.zeros(steps, dtype=bool)
        flags[-1] = steps == length  # ts >= max_episode_steps; the file's end is no timeout
        timeouts.append(flags)
    observations = np.concatenate(obs).astype(np.float32)
    xy_next = observations[1:, :2]
    # relabel_antmaze_rewards.py: float32 labels from observations[i + 1], then a 0 (int64)
    near = (np.linalg.norm(xy_next - GOAL, axis=1) <= GOAL_RADIUS).astype(np.float32)
    rewards = np.concatenate([near, np.array([0])], 0)
    terminals = np.concatenate([near, np.array([0])], 0)
    arrays = {
        "observations": observations,
        "actions": np.clip(rng.normal(0.0, 0.6, (ANT_STEPS, 8)), -1, 1).astype(np.float32),
        "rewards": rewards,
        "terminals": terminals,
        "timeouts": np.concatenate(timeouts),
        "infos/goal": np.concatenate(goal).astype(np.float32),
        "infos/qpos": np.concatenate(infos_qpos).astype(np.float32),
        "infos/qvel": np.concatenate(infos_qvel).astype(np.float32),
    }
    # Ground truth from the construction: a trajectory ends where one was simulated to end,
    # and (the readers' episode semantics) at every terminal step.
    trajectory_ends = {first + steps - 1 for first, steps in recorded}
    ends = sorted(trajectory_ends | {int(i) for i in np.flatnonzero(terminals)})
    displacement = np.linalg.norm(np.diff(observations[:, :2], axis=0), axis=1)
    inside = np.ones(ANT_STEPS - 1, dtype=bool)
    inside[[e for e in trajectory_ends if e < ANT_STEPS - 1]] = False
    facts = {
        "steps": ANT_STEPS,
        "observation_dim": 29,
        "action_dim": 8,
        "episode_starts": [0, *[e + 1 for e in ends]],
        "recorded_trajectory_ends": sorted(trajectory_ends),
        "unflagged_reset_steps": [RESET_STEP],
        "boundaries_added": 1,
        "terminal_steps": [int(i) for i in np.flatnonzero(terminals)],
        "timeout_steps": [int(i) for i in np.flatnonzero(arrays["timeouts"])],
        "rewarded_steps": int(rewards.sum()),
        "largest_step_inside_a_trajectory": float(displacement[inside].max()),
        "smallest_reset_jump": float(displacement[~inside].min()),
        "extras": ["infos/goal", "infos/qpos", "infos/qvel"],
        "dtypes": {key: str(value.dtype) for key, value in arrays.items()},
    }
    assert arrays["timeouts"][RESET_STEP] == 0 and terminals[RESET_STEP] == 0
    assert facts["rewarded_steps"] > 0, "episode 2 must reach the goal"
    return arrays, facts


def write_antmaze(path: Path) -> dict[str, object]:
    arrays, facts = antmaze_arrays()
    with h5py.File(path, "w") as handle:
        for key, value in arrays.items():  # the generator's key order, gzip as it writes
            handle.create_dataset(key, data=value, compression="gzip")
    return facts


def main(out: Path = OUT) -> None:
    out.mkdir(parents=True, exist_ok=True)
    expected = {
        "hopper-medium-v2.hdf5": write_hopper(out / "hopper-medium-v2.hdf5"),
        "antmaze-umaze-v2.hdf5": write_antmaze(out / "antmaze-umaze-v2.hdf5"),
    }
    (out / "EXPECTED.json").write_text(json.dumps(expected, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else OUT)
