"""The benchmark scripts still import, and the device check runs end to end at --tiny size."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"


def _load(path: Path):
    sys.path.insert(0, str(BENCHMARKS))
    try:
        spec = importlib.util.spec_from_file_location(f"bench_{path.stem}", path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module  # dataclasses look their module up here
        spec.loader.exec_module(module)
        return module
    finally:
        sys.path.remove(str(BENCHMARKS))


@pytest.mark.parametrize("path", sorted(BENCHMARKS.glob("*.py")), ids=lambda p: p.stem)
def test_benchmark_imports(path: Path) -> None:
    assert callable(_load(path).main)


def test_gpu_check_runs_tiny(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """``benchmarks/gpu.py --tiny``: every stage timed and rated, the run finished, one JSON."""
    monkeypatch.setenv("SUPERB_DATA", str(tmp_path / "data"))
    out = tmp_path / "gpu-check.json"
    report = _load(BENCHMARKS / "gpu.py").main(["--tiny", "--out", str(out)])
    written = json.loads(out.read_text())
    assert written["stages"] == report["stages"]
    names = [stage["name"] for stage in written["stages"]]
    assert names == ["qrn_fit", "qrn_propose", "policy_epoch", "iql_updates"]
    for stage in written["stages"]:
        assert stage["seconds"] > 0 and stage["tflop"] > 0 and stage["fraction_of_matmul"] > 0
    assert written["run"]["dataset"] == "pointmaze-large-stitch-singletask"
    assert written["run"]["data_size"] >= 2000 and written["matmul"]["tflops"] > 0
