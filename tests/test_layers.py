"""The layers import one way (docs/architecture.md, "Layers"), read from the source with ast.

    support        generic tools (YAML with lines, the toolchain): imports nothing of ours
    master         the co-simulation master, generic over FMUs: support only
    cosim physics  robot, kinematics, dynamics, ...: itself and support
    fmu_sources    the units: the physics, itself and support
    cosim.app      the application (every `cosim` command): anything

Every import counts, also those inside functions, and the module graph has no cycle.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("support", "master", "cosim", "fmu_sources")
ALLOWED = {  # layer -> the layers it may import
    "support": {"support"},
    "master": {"master", "support"},
    "physics": {"physics", "support"},
    "units": {"units", "physics", "support"},
    "app": {"app", "units", "physics", "master", "support"},
}


def layer(module: str) -> str | None:
    top = module.split(".")[0]
    if top == "cosim":
        return "app" if module == "cosim.app" or module.startswith("cosim.app.") else "physics"
    return {"support": "support", "master": "master", "fmu_sources": "units"}.get(top)


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def project_modules() -> dict[str, Path]:
    return {module_name(p): p for package in PACKAGES for p in (ROOT / package).rglob("*.py")}


def imports_of(path: Path, module: str, modules: dict[str, Path]) -> dict[str, int]:
    """The project modules ``module`` imports -> the line of the first such import."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found: dict[str, int] = {}

    def add(name: str, line: int) -> None:
        if layer(name) is not None:
            found.setdefault(name, line)

    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                add(alias.name, node.lineno)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            for alias in node.names:  # `from a import b` imports module a.b when it is one
                submodule = f"{base}.{alias.name}"
                add(submodule if submodule in modules else base, node.lineno)
    return found


def import_graph() -> dict[str, dict[str, int]]:
    modules = project_modules()
    return {name: imports_of(path, name, modules) for name, path in modules.items()}


def wrong_arrows(graph: dict[str, dict[str, int]]) -> list[str]:
    modules = project_modules()
    wrong = []
    for source, targets in graph.items():
        for target, line in targets.items():
            if layer(target) not in ALLOWED[layer(source)]:
                where = modules[source].relative_to(ROOT)
                wrong.append(
                    f"{where}:{line}: {source} ({layer(source)}) imports {target} ({layer(target)})"
                )
    return wrong


def cycles(graph: dict[str, dict[str, int]]) -> list[list[str]]:
    """One cycle through each module that lies on one (depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []
    found = []

    def visit(node: str) -> None:
        state[node] = 1
        path.append(node)
        for target in graph.get(node, {}):
            if target not in graph:
                continue
            if state.get(target) == 1:
                found.append(path[path.index(target) :] + [target])
            elif target not in state:
                visit(target)
        path.pop()
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node)
    return found


def test_every_module_belongs_to_a_layer():
    assert all(layer(m) for m in project_modules())
    assert "cosim.robot" in project_modules() and "cosim.app.cli" in project_modules()


def test_imports_go_one_way():
    assert wrong_arrows(import_graph()) == []


def test_no_import_cycles():
    assert cycles(import_graph()) == []


@pytest.mark.parametrize(
    "source, target",
    [
        ("cosim.robot", "master.scenario"),
        ("master.run", "cosim.app.cli"),
        ("fmu_sources.build", "cosim.app.locations"),
        ("support.toolchain", "fmu_sources.build"),
    ],
)
def test_a_wrong_arrow_is_reported(source, target):
    graph = import_graph()
    graph[source] = {**graph[source], target: 1}
    assert [w for w in wrong_arrows(graph) if f"imports {target}" in w]


def test_a_cycle_is_reported():
    graph = import_graph()
    graph["cosim.friction"] = {**graph["cosim.friction"], "cosim.drivetrain": 1}
    assert any("cosim.friction" in c and "cosim.drivetrain" in c for c in cycles(graph))
