"""The one-command device check: paper-size timings of every heavy stage, as one JSON file.

Run: ``make gpu-check`` (installs the ``gpu`` extra, then runs this), or
``.venv/bin/python benchmarks/gpu.py [--tiny] [--out FILE]``. ``--tiny`` runs the same code
paths at sizes a CPU finishes in seconds (CI runs it).

Stages, each timed after a compile call and rated against a square float32 matmul timed in the
same run (FLOPs count the matmuls only: 2 m k n each, backward twice the forward):

1. QRN fit: 5 members x 3 x 512, 20 quantiles, 1M states of 29 features, 5 epochs, batch 1024
   (the paper's AntMaze QRN);
2. label proposals for 1M states with that QRN;
3. one RvS policy epoch: 2 x 1024, 1M samples, batch 1024;
4. 10k IQL updates (2 x 256 networks, batch 256);
5. one ``superb run`` of SB(2) with the paper-antmaze preset on the largest dataset available:
   D4RL's ``antmaze-large-diverse-v2`` when its file is on disk, else the generated
   ``pointmaze-large-stitch-singletask`` at 1M transitions (100 evaluation episodes).

Budget, from FLOP counts (estimated, not measured: no accelerator was available when this was
written). Stages 1-4 are about 83 + 11 + 14 + 7 = 115 TFLOP; at 25 % of an H100's dense
float32 rate (about 50 TFLOP/s with TF32) that is under 10 s, plus compile time. Stage 5 is
3 QRN fits (250 TFLOP), proposals, 100 policy epochs of 2 x 1024 on 1M samples (about 1,300
TFLOP: about 2 min at that rate) and 100 evaluation episodes of up to 1000 steps on the CPU
(about 1-2 min); with the data generated first (about 2 min on one core) the whole check
should take 5-7 minutes on one H100-class GPU.

Output (``--out``, default ``runs/gpu-check.json``, written atomically)::

    {"devices": [...], "backend": "gpu", "tiny": false,
     "matmul": {"size": 8192, "seconds": s, "tflops": x},
     "stages": [{"name": "qrn_fit", "seconds": s, "tflop": f, "tflops": x,
                 "fraction_of_matmul": r, "sizes": {...}}, ...],
     "run": {"dataset": ..., "seconds": s, "sb2_score": ..., "run_dir": ...},
     "total_seconds": s}
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from throughput import forward_flops_per_state, layer_shapes, train_flops_per_sample

PAPER = {
    "matmul": 8192,
    "states": 1_000_000,
    "qrn_epochs": 5,
    "policy_samples": 1_000_000,
    "iql_updates": 10_000,
    "run_size": 1_000_000,
    "run_episodes": 100,
}
TINY = {
    "matmul": 256,
    "states": 4096,
    "qrn_epochs": 1,
    "policy_samples": 4096,
    "iql_updates": 200,
    "run_size": 2000,
    "run_episodes": 2,
}
OBS_DIM, ACT_DIM = 29, 8


def _timed(fn: Callable[[], Any]) -> float:
    start = time.perf_counter()
    out = fn()
    jax.block_until_ready(out)
    return time.perf_counter() - start


def _macs(sizes: tuple[int, ...]) -> int:
    return sum(a * b for a, b in itertools.pairwise(sizes))


def _train_flops(sizes: tuple[int, ...]) -> int:
    """Forward + backward matmul FLOPs per sample of an MLP with these layer sizes (the
    throughput benchmark's count: no gradient for the first layer's input)."""
    return train_flops_per_sample(list(itertools.pairwise(sizes)))


def matmul_peak(size: int) -> dict[str, float]:
    a = jnp.asarray(np.random.default_rng(0).normal(size=(size, size)), jnp.float32)
    op = jax.jit(jnp.dot)
    jax.block_until_ready(op(a, a))
    seconds = min(_timed(lambda: op(a, a)) for _ in range(5))
    return {"size": size, "seconds": seconds, "tflops": 2 * size**3 / seconds / 1e12}


def _stage(name: str, seconds: float, flops: float, peak: float, **sizes: Any) -> dict[str, Any]:
    tflops = flops / seconds / 1e12
    line = f"{name:<14} {seconds:8.2f} s {flops / 1e12:9.2f} TFLOP {tflops:7.3f} TFLOP/s"
    print(f"{line}  ({tflops / peak:.0%} of the matmul)", flush=True)
    return {
        "name": name,
        "seconds": seconds,
        "tflop": flops / 1e12,
        "tflops": tflops,
        "fraction_of_matmul": tflops / peak,
        "sizes": sizes,
    }


def qrn_stages(sizes: dict[str, int], peak: float) -> list[dict[str, Any]]:
    from superb.core.qrn import QRNConfig, propose_labels, train_qrn

    rng = np.random.default_rng(0)
    n = sizes["states"]
    states = rng.normal(size=(n, OBS_DIM)).astype(np.float32)
    labels = -rng.uniform(0, 300, size=n)
    config = QRNConfig(epochs=sizes["qrn_epochs"])
    # every timed call runs after a call with the same config and shapes (the config is a
    # static argument of the compiled epoch): the timed one pays no compile
    model = train_qrn(states, labels, config, seed=1)
    fit_seconds = _timed(lambda: train_qrn(states, labels, config, seed=0).params)
    propose_labels(model, states, top_k=5)
    propose_seconds = _timed(lambda: propose_labels(model, states, top_k=5))
    shapes = layer_shapes(OBS_DIM, config)
    samples = (n // config.batch_size) * config.batch_size * config.epochs
    fit_flops = train_flops_per_sample(shapes) * config.members * samples
    propose_flops = forward_flops_per_state(shapes, config.members) * n
    return [
        _stage("qrn_fit", fit_seconds, fit_flops, peak, states=n, epochs=config.epochs),
        _stage("qrn_propose", propose_seconds, propose_flops, peak, states=n),
    ]


def policy_stage(sizes: dict[str, int], peak: float) -> dict[str, Any]:
    from superb.agents.rvs import PolicyConfig, train_policy

    rng = np.random.default_rng(1)
    n = sizes["policy_samples"]
    obs = rng.normal(size=(n, OBS_DIM)).astype(np.float32)
    actions = rng.uniform(-1, 1, size=(n, ACT_DIM)).astype(np.float32)
    returns = -rng.uniform(0, 300, size=n)
    config = PolicyConfig(hidden=(1024, 1024), epochs=1, batch_size=1024)
    train_policy(obs, actions, returns, config, seed=1)  # the same shapes: compiles
    seconds = _timed(lambda: train_policy(obs, actions, returns, config, seed=0).params)
    flops = _train_flops((OBS_DIM + 1, 1024, 1024, 2 * ACT_DIM)) * n
    return _stage("policy_epoch", seconds, flops, peak, samples=n)


def iql_stage(sizes: dict[str, int], peak: float) -> dict[str, Any]:
    from superb.agents.iql import IQLConfig, train_iql

    rng = np.random.default_rng(2)
    n = 100_000 if sizes["iql_updates"] >= 10_000 else 2048
    obs = rng.normal(size=(n, OBS_DIM)).astype(np.float32)
    actions = rng.uniform(-1, 1, size=(n, ACT_DIM)).astype(np.float32)
    rewards, masks = -np.ones(n, np.float32), np.ones(n, np.float32)
    steps = sizes["iql_updates"]
    config = IQLConfig(steps=steps, chunk_steps=min(5000, steps))
    train_iql(obs, actions, rewards, obs, masks, config, seed=1)  # the same config: compiles
    seconds = _timed(lambda: train_iql(obs, actions, rewards, obs, masks, config, seed=0).params)
    hidden = config.hidden
    actor, value = (OBS_DIM, *hidden, ACT_DIM), (OBS_DIM, *hidden, 1)
    critic = (OBS_DIM + ACT_DIM, *hidden, 1)
    # forward + backward for the actor, the twin critics and the value; forwards of the
    # target critics and of the value at s' (the critic's target)
    trained = _train_flops(actor) + 2 * _train_flops(critic) + _train_flops(value)
    per_sample = trained + 2 * (2 * _macs(critic) + _macs(value))
    flops = per_sample * config.batch_size * steps
    return _stage("iql_updates", seconds, flops, peak, updates=steps, batch=config.batch_size)


def full_run(sizes: dict[str, int], tiny: bool, runs_dir: Path) -> dict[str, Any]:
    """SB(2) end to end with the paper-antmaze preset (tiny networks under ``--tiny``)."""
    from superb.envs import datasets, registry
    from superb.pipeline.config import apply_overrides, get_preset
    from superb.pipeline.plan import RunPlan
    from superb.pipeline.run import prepare_inputs, run_experiment
    from superb.pipeline.rundir import new_run_dir

    d4rl = "antmaze-large-diverse-v2"
    name = d4rl if datasets.is_available(registry.resolve(d4rl)) else None
    size = None
    if name is None:
        name, size = "pointmaze-large-stitch-singletask", sizes["run_size"]
    config = get_preset("paper-antmaze")
    if tiny:
        config = apply_overrides(
            config,
            [
                "qrn.members=2",
                "qrn.hidden=[16]",
                "qrn.epochs=1",
                "policy.hidden=[16]",
                "policy.epochs=1",
            ],
        )
    plan = RunPlan(
        dataset=name,
        methods=("superb",),
        iterations=(2,),
        data_size=size,
        eval_episodes=sizes["run_episodes"],
    )
    start = time.perf_counter()
    inputs = prepare_inputs(plan, config, progress=False)
    data_seconds = time.perf_counter() - start
    run_dir = new_run_dir(runs_dir, name)
    results = run_experiment(plan, config, run_dir, inputs=inputs, progress=False)
    seconds = time.perf_counter() - start
    last = results["records"]["sb2"][0]["last"] or {}
    print(f"superb run     {seconds:8.2f} s  ({name}, SB(2) score {last.get('score')})", flush=True)
    return {
        "dataset": name,
        "data_size": inputs.data.num_steps,
        "data_seconds": data_seconds,
        "seconds": seconds,
        "sb2_score": last.get("score"),
        "run_dir": str(run_dir),
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tiny", action="store_true", help="CPU-size smoke run (seconds)")
    parser.add_argument("--out", type=Path, default=Path("runs/gpu-check.json"))
    args = parser.parse_args(argv)
    sizes = TINY if args.tiny else PAPER
    start = time.perf_counter()
    devices = [str(d) for d in jax.devices()]
    print(f"JAX {jax.__version__}, backend {jax.default_backend()}, devices {devices}", flush=True)
    peak = matmul_peak(sizes["matmul"])
    print(f"matmul {peak['size']}^2 float32: {peak['tflops']:.3f} TFLOP/s", flush=True)
    stages = [*qrn_stages(sizes, peak["tflops"]), policy_stage(sizes, peak["tflops"])]
    stages.append(iql_stage(sizes, peak["tflops"]))
    with tempfile.TemporaryDirectory() as scratch:
        runs_dir = Path(scratch) if args.tiny else args.out.parent / "gpu-check-runs"
        run = full_run(sizes, args.tiny, runs_dir)
    report = {
        "devices": devices,
        "backend": jax.default_backend(),
        "tiny": args.tiny,
        "matmul": peak,
        "stages": stages,
        "run": run,
        "total_seconds": time.perf_counter() - start,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_name(args.out.name + ".tmp")
    tmp.write_text(json.dumps(report, indent=1))
    tmp.replace(args.out)
    print(f"wrote {args.out} ({report['total_seconds']:.0f} s in all)", flush=True)
    return report


if __name__ == "__main__":
    main(sys.argv[1:])
