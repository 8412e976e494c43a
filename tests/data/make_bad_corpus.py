"""Regenerate the malformed-file corpus in ``bad/``: ``python tests/data/make_bad_corpus.py``.

Every file is small and wrong in exactly one way; ``bad/EXPECTED.json`` maps each name to the
field its error must name and a piece of the message.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np

BAD = Path(__file__).parent / "bad"
N = 10


def d4rl_arrays() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(0)
    timeouts = np.zeros(N, bool)
    timeouts[[4, 9]] = True
    return {
        "observations": rng.normal(size=(N, 3)).astype(np.float32),
        "actions": rng.uniform(-1, 1, size=(N, 2)).astype(np.float32),
        "rewards": rng.normal(size=N).astype(np.float32),
        "terminals": np.zeros(N, bool),
        "timeouts": timeouts,
    }


def ogbench_arrays() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(1)
    terminals = np.zeros(N, bool)
    terminals[[4, 9]] = True
    return {
        "observations": rng.normal(size=(N, 3)).astype(np.float32),
        "actions": rng.uniform(-1, 1, size=(N, 2)).astype(np.float32),
        "terminals": terminals,
        "qpos": rng.normal(size=(N, 2)).astype(np.float32),
    }


def write_h5(name: str, arrays: dict[str, np.ndarray]) -> None:
    with h5py.File(BAD / name, "w") as handle:
        for key, value in arrays.items():
            handle.create_dataset(key, data=value)


def changed(base: dict[str, np.ndarray], **changes: object) -> dict[str, np.ndarray]:
    out = dict(base)
    for key, value in changes.items():
        if value is None:
            out.pop(key)
        else:
            out[key] = value  # type: ignore[assignment]
    return out


def main() -> None:
    if BAD.exists():
        shutil.rmtree(BAD)
    BAD.mkdir(parents=True)
    expected: dict[str, list[str]] = {}
    d4 = d4rl_arrays()

    def h5(name: str, arrays: dict[str, np.ndarray], field: str, message: str) -> None:
        write_h5(name, arrays)
        expected[name] = [field, message]

    h5("missing-rewards.hdf5", changed(d4, rewards=None), "rewards", "missing")
    h5(
        "mismatched-lengths.hdf5",
        changed(d4, actions=d4["actions"][:-1]),
        "actions",
        "has 9 steps, expected 10",
    )
    nan = d4["rewards"].copy()
    nan[3] = np.nan
    h5("nan-rewards.hdf5", changed(d4, rewards=nan), "rewards", "contains nan at step 3")
    h5(
        "string-actions.hdf5",
        changed(d4, actions=np.array([b"left"] * N)),
        "actions",
        "must hold numbers",
    )
    h5("empty.hdf5", {k: v[:0] for k, v in d4.items()}, "observations", "the dataset is empty")
    h5(
        "bad-terminals.hdf5",
        changed(d4, terminals=np.array([0, 0, 2] + [0] * 7)),
        "terminals",
        "must be boolean or 0/1, found 2 at step 2",
    )
    h5(
        "rank-2-rewards.hdf5",
        changed(d4, rewards=d4["rewards"][:, None]),
        "rewards",
        "must have rank 1",
    )
    inf = d4["observations"].copy()
    inf[6, 1] = np.inf
    h5(
        "inf-next-observations.hdf5",
        changed(d4, next_observations=inf),
        "next_observations",
        "contains inf at step 6",
    )
    write_h5("object-infos.hdf5", d4)
    with h5py.File(BAD / "object-infos.hdf5", "a") as handle:
        handle.create_dataset("infos/goal", data=["a"] * N, dtype=h5py.string_dtype())
    expected["object-infos.hdf5"] = ["infos/goal", "holds variable-length/object data"]
    write_h5("truncated.hdf5", changed(d4, observations=np.zeros((N, 4000), np.float32)))
    raw = (BAD / "truncated.hdf5").read_bytes()
    (BAD / "truncated.hdf5").write_bytes(raw[: len(raw) // 2])
    expected["truncated.hdf5"] = ["file", "not a readable HDF5 file"]
    (BAD / "not-hdf5.hdf5").write_text("observations,actions\n1,2\n")
    expected["not-hdf5.hdf5"] = ["file", "not a readable HDF5 file"]

    og = ogbench_arrays()

    def npz(name: str, arrays: dict[str, np.ndarray], field: str, message: str) -> None:
        np.savez(BAD / name, **arrays)
        expected[name] = [field, message]

    npz(
        "pickled-objects.npz",
        changed(og, qpos=np.array([{"x": 1}] * N, dtype=object)),
        "qpos",
        "holds pickled Python objects",
    )
    npz("missing-terminals.npz", changed(og, terminals=None), "terminals", "missing")
    single = og["terminals"].copy()
    single[[3]] = True  # entries 3 and 4 both end: a trajectory of one entry, no transition
    npz(
        "zero-length-episode.npz",
        changed(og, terminals=single),
        "terminals",
        "trajectory ending at entry 4 has no transition",
    )
    obs = og["observations"].copy()
    obs[2, 0] = np.nan
    npz(
        "nan-observations.npz",
        changed(og, observations=obs),
        "observations",
        "contains nan at step 2",
    )
    npz(
        "mismatched.npz",
        changed(og, actions=og["actions"][:-1]),
        "actions",
        "has 9 entries, expected 10",
    )
    open_end = og["terminals"].copy()
    open_end[-1] = False
    npz(
        "open-last-trajectory.npz",
        changed(og, terminals=open_end),
        "terminals",
        "the last entry must end a trajectory",
    )
    np.savez(BAD / "truncated.npz", **changed(og, observations=np.zeros((N, 4000), np.float32)))
    raw = (BAD / "truncated.npz").read_bytes()
    (BAD / "truncated.npz").write_bytes(raw[: len(raw) // 2])
    expected["truncated.npz"] = ["file", "not a readable .npz archive"]

    folder = BAD / "minari-no-metadata" / "data"
    folder.mkdir(parents=True)
    write_h5("minari-no-metadata/data/main_data.hdf5", {"episode_0/rewards": np.zeros(3)})
    expected["minari-no-metadata"] = ["metadata.json", "missing: not a Minari dataset folder"]

    (BAD / "EXPECTED.json").write_text(json.dumps(expected, indent=1, sort_keys=True) + "\n")
    print(f"wrote {len(expected)} malformed files to {BAD}")


if __name__ == "__main__":
    main()
