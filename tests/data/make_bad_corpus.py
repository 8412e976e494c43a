"""Regenerate the malformed-file corpus in ``bad/``: ``python tests/data/make_bad_corpus.py``.

Every file is small and wrong in exactly one way; ``bad/EXPECTED.json`` maps each name to the
field its error must name and a piece of the message.
"""

from __future__ import annotations

import io
import json
import shutil
import zipfile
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


def npy_bytes(array: np.ndarray, *, shape: tuple[int, ...] | None = None, cut: int = 0) -> bytes:
    """``array`` as a .npy file; ``shape`` overrides the header's, ``cut`` drops final bytes."""
    buffer = io.BytesIO()
    header = np.lib.format.header_data_from_array_1_0(array)
    if shape is not None:
        header["shape"] = shape
    np.lib.format.write_array_header_1_0(buffer, header)
    buffer.write(array.tobytes())
    raw = buffer.getvalue()
    return raw[: len(raw) - cut]


def write_npz_members(name: str, members: dict[str, bytes]) -> None:
    """An .npz archive whose members are given as raw .npy bytes (may be malformed)."""
    with zipfile.ZipFile(BAD / name, "w") as archive:
        for key, raw in members.items():
            archive.writestr(f"{key}.npy", raw)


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
    h5(
        "rank-3-observations.hdf5",
        changed(d4, observations=np.zeros((N, 2, 2), np.float32)),
        "observations",
        "must have rank 2 (steps, features), found shape (10, 2, 2): flatten image/array "
        "observations first",
    )
    h5(
        "no-action-features.hdf5",
        changed(d4, actions=np.zeros((N, 0), np.float32)),
        "actions",
        "has no features (shape (10, 0))",
    )
    huge = d4["rewards"].astype(np.float64)
    huge[5] = 1e302  # finite, but not in float32
    h5(
        "huge-rewards.hdf5",
        changed(d4, rewards=huge),
        "rewards",
        "has 1e+302 at step 5, beyond the float32 range",
    )
    # A header claiming 13 TB in a file of a few KB (chunks never written): no reader may
    # believe it and allocate.
    write_h5("huge-length.hdf5", changed(d4, observations=None))
    with h5py.File(BAD / "huge-length.hdf5", "a") as handle:
        handle.create_dataset(
            "observations", shape=(2**40, 3), dtype=np.float32, chunks=(1024, 3), compression="gzip"
        )
    expected["huge-length.hdf5"] = [
        "observations",
        "claims shape (1099511627776, 3) of float32 (13.2 TB), more than a file of",
    ]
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
    bad_masks = np.ones(N, np.float32)
    bad_masks[3] = 2
    npz(
        "bad-masks.npz",
        changed(og, masks=bad_masks),
        "masks",
        "must be boolean or 0/1, found 2.0 at entry 3",
    )
    npz(
        "rank-2-masks.npz",
        changed(og, masks=np.ones((N, 1), np.float32)),
        "masks",
        "must have rank 1 (one per entry), found shape (10, 1)",
    )
    npz(
        "no-features.npz",
        changed(og, observations=np.zeros((N, 0), np.float32)),
        "observations",
        "has no features (shape (8, 0))",
    )
    np.save(BAD / "npy-renamed.npy", og["observations"])
    (BAD / "npy-renamed.npy").rename(BAD / "npy-renamed.npz")
    expected["npy-renamed.npz"] = ["file", "is a single .npy array, not an .npz archive"]
    members = {key: npy_bytes(value) for key, value in og.items()}
    write_npz_members(
        "truncated-member.npz", members | {"observations": npy_bytes(og["observations"], cut=60)}
    )
    expected["truncated-member.npz"] = [
        "observations",
        "the archive member is truncated or corrupt: its header claims shape (10, 3) of float32 "
        "(120 bytes), the member holds 60 bytes",
    ]
    write_npz_members(
        "huge-length.npz",
        members | {"observations": npy_bytes(og["observations"], shape=(2**40, 3))},
    )
    expected["huge-length.npz"] = [
        "observations",
        "the archive member is truncated or corrupt: its header claims shape (1099511627776, 3) "
        "of float32 (13.2 TB), the member holds 120 bytes",
    ]
    np.savez(BAD / "truncated.npz", **changed(og, observations=np.zeros((N, 4000), np.float32)))
    raw = (BAD / "truncated.npz").read_bytes()
    (BAD / "truncated.npz").write_bytes(raw[: len(raw) // 2])
    expected["truncated.npz"] = ["file", "not a readable .npz archive"]

    folder = BAD / "minari-no-metadata" / "data"
    folder.mkdir(parents=True)
    write_h5("minari-no-metadata/data/main_data.hdf5", {"episode_0/rewards": np.zeros(3)})
    expected["minari-no-metadata"] = ["metadata.json", "missing: not a Minari dataset folder"]
    folder = BAD / "minari-no-data-file" / "data"
    folder.mkdir(parents=True)
    (folder / "metadata.json").write_text(
        json.dumps({"dataset_id": "bad/no-data-file-v0", "data_format": "hdf5"}) + "\n"
    )
    expected["minari-no-data-file"] = [
        "data/main_data.hdf5",
        "missing: the Minari dataset has metadata.json but no data file",
    ]

    (BAD / "EXPECTED.json").write_text(json.dumps(expected, indent=1, sort_keys=True) + "\n")
    print(f"wrote {len(expected)} malformed files to {BAD}")


if __name__ == "__main__":
    main()
