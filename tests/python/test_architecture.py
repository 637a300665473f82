"""The package's layers: every import of every module (parsed, not run) goes down, never up,
and no chain of imports comes back to where it started."""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "python" / "vmserv"

#: Areas from the lowest up; a module may import its own area and the areas below it.
LAYERS: list[tuple[str, ...]] = [
    (
        "vmserv",
        "vmserv._core",
        "vmserv.schema",
        "vmserv.progress",
        "vmserv.image_files",
        "vmserv.image_encodings",
        "vmserv.yaml_files",
    ),
    ("vmserv.geometry",),
    ("vmserv.sim",),
    ("vmserv.memory",),
    ("vmserv.robots",),
    ("vmserv.control",),
    ("vmserv.experiments",),
    ("vmserv.ros",),
    ("vmserv.cli",),
]
#: Ground-truth helpers for tests (as numpy.testing): they may import any area; only the
#: evaluation code (experiments, command line) may import them, the method never does.
HELPERS = ("vmserv.testing",)
HELPER_USERS = ("vmserv.experiments", "vmserv.cli")


def module_names(root: Path) -> dict[str, Path]:
    """Dotted name -> file of every module under ``root`` (a package folder)."""
    out = {}
    for f in sorted(root.rglob("*.py")):
        parts = list(f.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def imports_of(name: str, path: Path, known: set[str]) -> set[str]:
    """The package modules ``name`` imports anywhere in its file (lazy imports included)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in known else mod for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in known:  # "vmserv.memory.features.X" -> the module that holds X
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


def layer_of(name: str) -> int | None:
    best, level = -1, None
    for i, names in enumerate(LAYERS):
        for prefix in names:
            if (name == prefix or name.startswith(prefix + ".")) and len(prefix) > best:
                best, level = len(prefix), i
    return level


def violations(root: Path) -> tuple[list[str], list[list[str]]]:
    """(imports that reach up or into a helper, import cycles) of the package under ``root``."""
    modules = module_names(root)
    known = set(modules) | {f"{root.name}._core"}
    graph = nx.DiGraph()
    upward = []
    for name, path in modules.items():
        graph.add_node(name)
        for target in imports_of(name, path, known):
            graph.add_edge(name, target)
            if name.startswith(HELPERS):
                continue
            if target.startswith(HELPERS) and not name.startswith(HELPER_USERS):
                upward.append(f"{name} imports the helper {target}")
                continue
            here, there = layer_of(name), layer_of(target)
            if here is None or there is None:
                upward.append(f"{name} -> {target}: a module outside the known areas")
            elif there > here:
                upward.append(f"{name} (area {here}) imports {target} (area {there}, higher)")
    return upward, list(nx.simple_cycles(graph))


def test_no_module_imports_a_higher_area_and_there_is_no_cycle():
    upward, cycles = violations(PACKAGE)
    assert not upward, "\n".join(upward)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c + c[:1]) for c in cycles)


def test_only_the_command_line_knows_argparse():
    users = []
    for name, path in module_names(PACKAGE).items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            if "argparse" in names and not (name == "vmserv.cli" or name.startswith("vmserv.cli.")):
                users.append(name)
    assert not users, f"argparse outside vmserv.cli: {users}"


def test_every_area_is_a_layer():
    areas = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()}
    layered = {n.split(".")[1] for names in LAYERS for n in names if n.count(".") == 1}
    assert areas - {"data"} <= layered, areas - layered


@pytest.fixture
def fake_package(tmp_path):
    """A package shaped like vmserv, with one upward import and one cycle planted in it."""
    root = tmp_path / "vmserv"
    for area in ("geometry", "memory", "control"):
        (root / area).mkdir(parents=True)
        (root / area / "__init__.py").write_text("")
    (root / "__init__.py").write_text("from vmserv import _core\n")
    (root / "geometry" / "poses.py").write_text("import numpy\n")
    (root / "memory" / "a.py").write_text("from vmserv.memory import b\n")
    (root / "memory" / "b.py").write_text("def f():\n    from . import a\n")
    (root / "memory" / "c.py").write_text("from ..control.loop import run\n")
    (root / "memory" / "d.py").write_text("import vmserv.testing\n")
    (root / "testing.py").write_text("from vmserv.control import loop\n")
    (root / "control" / "loop.py").write_text("from vmserv.geometry.poses import se3_exp\n")
    return root


def test_the_checker_finds_an_upward_import_and_a_cycle(fake_package):
    upward, cycles = violations(fake_package)
    assert upward == [
        "vmserv.memory.c (area 3) imports vmserv.control.loop (area 5, higher)",
        "vmserv.memory.d imports the helper vmserv.testing",
    ]
    assert sorted(map(sorted, cycles)) == [["vmserv.memory.a", "vmserv.memory.b"]]
