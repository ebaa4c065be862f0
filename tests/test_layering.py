"""The architecture, checked: which package may import which (every import, also the ones
inside functions), and no import cycles between packages."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "src" / "rotipbot"
# what each package may use besides itself; the strategy must run on a real robot
ALLOWED = {
    "control": {"hardware", "perception", "vision", "geometry", "sensor", "exceptions", "_atomic"},
    "hardware": {
        "geometry",
        "sensor",
        "exceptions",
        "_atomic",
    },  # drivers: a camera pose needs the mount and the sensor model
    "perception": {"hardware", "geometry", "sensor", "exceptions", "_atomic"},
    "geometry": {"exceptions"},
    "vision": {"geometry", "perception", "exceptions"},
}


def package_imports() -> dict[str, set[str]]:
    graph: dict[str, set[str]] = {}
    for path in ROOT.rglob("*.py"):
        rel = path.relative_to(ROOT).parts
        pkg = rel[0].removesuffix(".py")
        deps = graph.setdefault(pkg, set())
        for node in ast.walk(ast.parse(path.read_text())):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom) and node.level == 0
                else []
            )
            for n in names:
                parts = n.split(".")
                if parts[0] == "rotipbot" and len(parts) > 1 and parts[1] != pkg:
                    deps.add(parts[1])
    return graph


@pytest.mark.parametrize("pkg", sorted(ALLOWED))
def test_a_package_imports_only_what_its_layer_may(pkg):
    extra = package_imports()[pkg] - ALLOWED[pkg]
    assert not extra, f"rotipbot.{pkg} imports {sorted(extra)}"


def test_no_import_cycles_between_packages():
    graph = {k: v - {"cli"} for k, v in package_imports().items() if k not in ("cli", "__init__")}

    def reach(start: str) -> set[str]:
        seen, todo = set(), list(graph.get(start, ()))
        while todo:
            n = todo.pop()
            if n not in seen:
                seen.add(n)
                todo.extend(graph.get(n, ()))
        return seen

    cycles = sorted(p for p in graph if p in reach(p))
    assert not cycles, f"packages on an import cycle: {cycles} ({ {p: sorted(graph[p]) for p in cycles} })"


def test_the_walk_finds_known_imports_also_inside_functions():
    """A positive control: experiments uses sim, and the CLI loads every back-end lazily."""
    g = package_imports()
    assert "sim" in g["experiments"] and "hardware" in g["control"]
    assert {"experiments", "sim", "calibration"} <= g["cli"]


def private_imports(root: Path = ROOT) -> list[str]:
    """``from rotipbot.<other package>... import _name``: another package's private names."""
    found = []
    for path in root.rglob("*.py"):
        pkg = path.relative_to(root).parts[0].removesuffix(".py")
        for node in ast.walk(ast.parse(path.read_text())):
            if (
                isinstance(node, ast.ImportFrom)
                and node.level == 0
                and (node.module or "").startswith("rotipbot.")
            ):
                other = node.module.split(".")[1]
                found += [
                    f"{path.relative_to(root)}: {node.module}.{a.name}"
                    for a in node.names
                    if other != pkg and a.name.startswith("_") and not a.name.startswith("__")
                ]
    return found


def test_no_package_imports_another_packages_private_names(tmp_path):
    assert not private_imports(), private_imports()
    # a positive control: the walk sees such an import
    (tmp_path / "control").mkdir()
    (tmp_path / "control" / "m.py").write_text("from rotipbot.sensor.calibration import _hidden\n")
    assert private_imports(tmp_path) == ["control/m.py: rotipbot.sensor.calibration._hidden"]
