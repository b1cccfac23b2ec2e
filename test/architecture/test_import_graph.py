"""The packages' import graph: no cycle anywhere (imports inside functions included), and the rooms import
only downwards.

Every module of planner_scp and choreographer_sim is parsed with ``ast``; an edge is any ``import`` or
``from ... import`` of one of their modules, at module level or inside a function, with relative imports
resolved and ``from package import module`` counted as an import of that module.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("planner_scp", "choreographer_sim")

#: room -> the rooms it may import (besides itself); a room is a package's first sub-package or module
ALLOWED = {
    "planner_scp.core": set(),
    "planner_scp.files": {"planner_scp.core", "planner_scp.scp"},  # a problem file's solver: section
    "planner_scp.guesses": {"planner_scp.core"},
    "planner_scp.scp": {"planner_scp.core", "planner_scp.guesses"},
    "planner_scp.learning": {"planner_scp.core", "planner_scp.files", "planner_scp.guesses", "planner_scp.scp"},
    "planner_scp.ros": {"planner_scp.core", "planner_scp.files", "planner_scp.guesses", "planner_scp.scp",
                        "planner_scp.learning"},
    "planner_scp.cli": {"planner_scp.core", "planner_scp.files", "planner_scp.scp", "planner_scp.learning"},
}


def module_files(root: Path = ROOT) -> dict[str, Path]:
    """Dotted module name -> source file, for every module of PACKAGES."""
    out = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def import_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    """Module -> the modules of ``modules`` it imports anywhere in its source."""

    def known(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        edges: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                edges.update(filter(None, (known(alias.name) for alias in node.names)))
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package[: len(package) - node.level + 1]
                    source = ".".join(base + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                for alias in node.names:
                    target = f"{source}.{alias.name}"
                    found = target if target in modules else known(source)
                    if found:
                        edges.add(found)
        edges.discard(name)
        graph[name] = edges
    return graph


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return cycles


def room(module: str) -> str:
    return ".".join(module.split(".")[:2])


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    return import_graph(module_files())


def test_no_import_cycle(graph):
    cycles = find_cycles(graph)
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_the_cycle_finder_finds_a_function_level_cycle(tmp_path):
    """The test above can fail: a lazy import inside a function closes a cycle the finder reports."""
    pkg = tmp_path / "planner_scp"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from planner_scp import b\n")
    (pkg / "b.py").write_text("def f():\n    from . import a\n")
    (pkg / "c.py").write_text("import planner_scp.a\n")
    modules = {k: v for k, v in module_files(tmp_path).items() if k.startswith("planner_scp")}
    assert find_cycles(import_graph(modules)) == [["planner_scp.a", "planner_scp.b"]]


def test_rooms_import_only_downwards(graph):
    bad = sorted(f"{src} -> {dst}" for src, dsts in graph.items() for dst in dsts
                 if room(src) in ALLOWED and room(dst) != room(src) and room(dst).startswith("planner_scp.")
                 and room(dst) not in ALLOWED[room(src)] and dst != "planner_scp")
    assert not bad, "imports against the layering: " + ", ".join(bad)


def test_the_core_never_imports_choreographer_sim(graph):
    bad = sorted(f"{s} -> {d}" for s, ds in graph.items() for d in ds
                 if s.startswith("planner_scp") and d.startswith("choreographer_sim"))
    assert not bad, bad


def test_only_the_one_process_system_imports_the_planner_node(graph):
    importers = sorted(s for s, ds in graph.items() if "planner_scp.ros.node" in ds and s.startswith("choreographer_sim"))
    assert importers == ["choreographer_sim.ros.system"]


def test_rclpy_only_in_the_ros_rooms():
    """Outside planner_scp.ros and choreographer_sim.ros nothing imports rclpy (nor a message package)."""
    ros_roots = ("rclpy", "std_msgs", "geometry_msgs", "nav_msgs", "trajectory_msgs", "visualization_msgs",
                 "diagnostic_msgs", "rcl_interfaces", "builtin_interfaces", "rosgraph_msgs", "std_srvs")
    bad = []
    for name, path in module_files().items():
        if name.startswith(("planner_scp.ros", "choreographer_sim.ros")):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            targets = ([a.name for a in node.names] if isinstance(node, ast.Import)
                       else [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level else [])
            bad += [f"{name}: {t}" for t in targets if t.split(".")[0] in ros_roots]
    assert not bad, bad
