"""The package's layout: no import cycles, and each room imports only the rooms below it.

Rooms, bottom up: ``errors`` and ``common`` (infrastructure), ``data`` (trajectories, formats,
generators), ``core`` (the paper's method) and ``agents`` (learners), ``envs`` (registry,
environments, evaluation), ``tabular`` (exact worked examples); beside each other above them
``pipeline`` (running an experiment) and ``behaviour`` (training the behaviour policies the
generators read); ``reporting`` (over many runs) above ``pipeline``, ``sweeps`` above both,
and ``cli`` on top. Every import counts, also those inside functions.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "superb"
# room -> rooms it may import (besides itself)
ALLOWED: dict[str, set[str]] = {
    "errors": set(),
    "common": {"errors"},
    "data": {"errors", "common"},
    "core": {"errors", "common", "data"},
    "agents": {"errors", "common", "data"},
    "envs": {"errors", "common", "data"},
    "tabular": {"errors", "common", "data", "core"},
    "pipeline": {"errors", "common", "data", "core", "agents", "envs"},
    "behaviour": {"errors", "common", "data", "agents", "envs"},
    "reporting": {"errors", "common", "data", "envs", "pipeline"},
    "sweeps": {"errors", "common", "data", "envs", "pipeline", "reporting"},
    "cli": {
        "errors",
        "common",
        "data",
        "core",
        "agents",
        "envs",
        "tabular",
        "pipeline",
        "behaviour",
        "reporting",
        "sweeps",
    },
    "__init__": {"errors"},
}


def module_name(path: Path) -> str:
    parts = path.relative_to(SRC.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path) -> set[str]:
    """Every ``superb.*`` module ``path`` imports (a name imported from a package counts as
    its submodule when one exists)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("superb")}
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("superb"):
            for alias in node.names:
                sub = f"{node.module}.{alias.name}"
                exists = (SRC.parent / Path(*sub.split("."))).with_suffix(".py").exists()
                found.add(sub if exists else node.module)
    return found


GRAPH = {module_name(p): imports(p) for p in SRC.rglob("*.py")}


def room(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def test_no_import_cycles() -> None:
    seen: dict[str, int] = {}  # 1: on the current path, 2: done

    def visit(module: str, path: list[str]) -> None:
        seen[module] = 1
        for target in sorted(GRAPH.get(module, ())):
            if target not in GRAPH:
                continue
            if seen.get(target) == 1:
                cycle = [*path[path.index(target) :], target] if target in path else [target]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if target not in seen:
                visit(target, [*path, target])
        seen[module] = 2

    for module in sorted(GRAPH):
        if module not in seen:
            visit(module, [module])


def test_rooms_import_only_the_rooms_below() -> None:
    wrong = sorted(
        f"{module} imports {target}"
        for module, targets in GRAPH.items()
        for target in targets
        if room(target) != room(module) and room(target) not in ALLOWED[room(module)]
    )
    assert not wrong, wrong


def test_every_room_is_known() -> None:
    assert {room(m) for m in GRAPH} <= set(ALLOWED)


def test_the_rooms_are_layered() -> None:
    """The rule itself has no cycle: a room never may import one that may import it."""
    below: dict[str, set[str]] = {}

    def reach(name: str, path: tuple[str, ...]) -> set[str]:
        assert name not in path, "rooms in a cycle: " + " -> ".join([*path, name])
        if name not in below:
            below[name] = set(ALLOWED[name])
            for lower in ALLOWED[name]:
                below[name] |= reach(lower, (*path, name))
        return below[name]

    for name in ALLOWED:
        reach(name, ())


def test_the_cli_may_import_every_room() -> None:
    assert ALLOWED["cli"] == set(ALLOWED) - {"cli", "__init__"}


def test_the_experiment_pipeline_never_imports_the_behaviour_room() -> None:
    """``superb run`` reads behaviour policies only as data (the shipped assets, the
    generators); training them is ``superb data``'s job, never a run's."""
    wrong = sorted(
        f"{module} imports {target}"
        for module, targets in GRAPH.items()
        if room(module) in ("pipeline", "reporting", "sweeps")
        for target in targets
        if room(target) == "behaviour"
    )
    assert not wrong, wrong


def test_the_command_line_is_its_own_room() -> None:
    assert not (SRC / "pipeline" / "cli.py").exists()
    assert (SRC / "cli" / "__init__.py").exists()
    assert not any(room(t) == "cli" for m, ts in GRAPH.items() if room(m) != "cli" for t in ts)


def test_the_project_text_points_to_nothing_outside_it() -> None:
    """Code, tests, docs and READMEs never cite a file outside the repository."""
    root = SRC.parents[1]
    outside = ("DESIGN" + ".md", "../" + "shared")
    texts = [root / "README.md", root / "Makefile", root / "pyproject.toml"]
    for folder in ("src", "tests", "docs", "benchmarks", "experiments"):
        texts += [p for p in (root / folder).rglob("*") if p.suffix in (".py", ".md", ".toml")]
    cited = [
        f"{path.relative_to(root)}: {word}"
        for path in texts
        if "egg-info" not in str(path)
        for word in outside
        if word in path.read_text(encoding="utf-8", errors="replace")
    ]
    assert not cited, cited


# How the project was made is not what it says of itself: no working periods counted by
# ordinal, no machine histories, no temporary folders of some machine, no internal issue
# numbers (a D4RL issue cited as "issue #146" is a source, and stays).
SELF_NARRATION = re.compile(
    r"/tmp/"
    r"|\bsessions?\b"
    r"|\b(?:eighth|ninth|tenth|eleventh|twelfth|[a-z]+teenth|twentieth|twenty-[a-z]+)"
    r"\s+(?:session|machine|working period)"
    r"|\b(?:earlier|new|last) (?:session's )?machine\b"
    r"|\bissues? [0-9]",
    re.IGNORECASE,
)


def test_the_project_speaks_of_itself_only() -> None:
    """README, docs, experiment records, benchmarks' figures and code say what holds and how
    it was measured, never how the team worked."""
    root = SRC.parents[1]
    texts = [root / "README.md"]
    for folder in ("src", "docs", "benchmarks", "experiments"):
        texts += [
            p for p in (root / folder).rglob("*") if p.suffix in (".py", ".md", ".toml", ".json")
        ]
    found = [
        f"{path.relative_to(root)}:{number}: {match.group(0)!r}"
        for path in texts
        if "egg-info" not in str(path) and "/sweep/" not in str(path)
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
        for match in [SELF_NARRATION.search(line)]
        if match
    ]
    assert not found, "\n".join(found)


# An absolute folder of the machine that wrote a record: a home, a checkout, a temporary or
# cache folder (records name the data folder as $SUPERB_DATA and run folders relative to
# their sweep).
MACHINE_FOLDER = re.compile(r"(?<![\w.~$:/-])/(?:root|home|work|tmp|Users|mnt|opt|var)/")


def test_committed_records_name_no_folder_of_the_machine_that_wrote_them() -> None:
    root = SRC.parents[1]
    records = [
        p
        for folder in (root / "experiments", root / "benchmarks", SRC / "data")
        for p in folder.rglob("*")
        if p.suffix in (".json", ".jsonl", ".md", ".csv")
    ]
    assert len(records) > 100
    found = [
        f"{path.relative_to(root)}:{number}: {match.group(0)!r}"
        for path in records
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1)
        for match in [MACHINE_FOLDER.search(line)]
        if match
    ]
    assert not found, "\n".join(found[:20])


def test_a_record_names_the_data_folder_as_superb_data(tmp_path, monkeypatch) -> None:
    from superb.envs.registry import portable_path

    monkeypatch.setenv("SUPERB_DATA", str(tmp_path / "data"))
    inside = tmp_path / "data" / "generated" / "hopper-medium-n200000-s0.hdf5"
    assert portable_path(inside) == "$SUPERB_DATA/generated/hopper-medium-n200000-s0.hdf5"
    assert portable_path(str(inside)) == portable_path(inside)
    assert portable_path("mine/hopper.hdf5") == "mine/hopper.hdf5"  # a user's file: as given
    assert portable_path(tmp_path / "datasets" / "x.hdf5") == str(tmp_path / "datasets" / "x.hdf5")
