"""The rooms of atlas_sim keep to what their docstrings say they may import.

Every import of every Python file of the atlas packages is read with ``ast`` (imports inside
functions included: a lazy import is still a dependency), resolved to the module it names,
and checked against the rules of the rooms (atlas_sim/*/__init__.py):

- only ``atlas_sim/ros/`` imports rclpy;
- ``atlas_sim/run/`` imports no mode, ros or bag module;
- ``atlas_sim/bag/`` imports no mode and no ros module;
- ``atlas_sim/ros/`` imports no mode;
- atlas_io imports neither atlas_sim nor rclpy;
- no two modules import each other.
"""

from __future__ import annotations

import ast
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGES = sorted(
    d for d in os.listdir(ROOT) if d.startswith("atlas_") and os.path.isfile(os.path.join(ROOT, d, "__init__.py"))
)


def _module_of(path: str) -> str:
    rel = os.path.relpath(path, ROOT)[:-3].split(os.sep)
    if rel[-1] == "__init__":
        rel = rel[:-1]
    return ".".join(rel)


def _files() -> dict[str, str]:
    out = {}
    for pkg in PACKAGES:
        for dirpath, _dirs, names in os.walk(os.path.join(ROOT, pkg)):
            for name in names:
                if name.endswith(".py"):
                    path = os.path.join(dirpath, name)
                    out[_module_of(path)] = path
    return out


FILES = _files()


def _imports(module: str) -> set[str]:
    """The modules ``module`` imports: ``from a.b import c`` names a.b.c where that is a module
    of the tree, else a.b."""
    path = FILES[module]
    tree = ast.parse(open(path).read(), path)
    package = module if path.endswith("__init__.py") else module.rpartition(".")[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
            for a in node.names:
                full = f"{base}.{a.name}"
                out.add(full if full in FILES else base)
    return out


IMPORTS = {m: _imports(m) for m in FILES}


def _under(module: str, prefix: str) -> bool:
    return module == prefix or module.startswith(prefix + ".")


def _breaches(room: str, forbidden: tuple[str, ...]) -> list[str]:
    return sorted(
        f"{m} imports {i}"
        for m, imps in IMPORTS.items()
        if _under(m, room)
        for i in imps
        for f in forbidden
        if _under(i, f)
    )


def test_the_tree_is_found():
    for m in (
        "atlas_sim.cli",
        "atlas_sim.run.scenario",
        "atlas_sim.modes.composed",
        "atlas_sim.ros.master",
        "atlas_sim.bag.recorder",
        "atlas_sim.bench.cli",
        "atlas_io.typestore",
    ):
        assert m in FILES, m
    assert "atlas_sim.run.scenario" in IMPORTS["atlas_sim.modes.composed"] or any(
        _under(i, "atlas_sim.run") for i in IMPORTS["atlas_sim.modes.composed"]
    )


def test_only_the_ros_room_imports_rclpy():
    bad = sorted(
        f"{m} imports {i}"
        for m, imps in IMPORTS.items()
        if not _under(m, "atlas_sim.ros")
        for i in imps
        if _under(i, "rclpy")
    )
    assert not bad, bad


@pytest.mark.parametrize(
    "room, forbidden",
    [
        ("atlas_sim.run", ("atlas_sim.modes", "atlas_sim.ros", "atlas_sim.bag")),
        ("atlas_sim.bag", ("atlas_sim.modes", "atlas_sim.ros")),
        ("atlas_sim.ros", ("atlas_sim.modes",)),
        ("atlas_io", ("atlas_sim", "rclpy")),
    ],
)
def test_room_imports(room, forbidden):
    bad = _breaches(room, forbidden)
    assert not bad, bad


def test_no_two_modules_import_each_other():
    pairs = sorted(
        {
            tuple(sorted((a, b)))
            for a, imps in IMPORTS.items()
            for b in imps
            if b != a and b in IMPORTS and a in IMPORTS[b]
        }
    )
    assert not pairs, pairs
