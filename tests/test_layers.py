"""The package's import graph: no cycles, and every import points down the layers.

Imports inside functions count too: a lazy import that points upwards is still an arrow the
wrong way (it only hides the cycle until the function runs).
"""
from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "vltsafe_bench"

# Lowest first. A module may import its own layer (without a cycle) and the layers below it.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("files", "processes", "core"),
    ("arguments", "sim", "domains", "cells", "methods"),
    ("envs",),
    ("policies", "algos", "planner", "scripted"),
    ("eval",),  # measurement
    ("demonstrations", "specifiers"),
    ("training", "train"),
    ("report",),  # reporting
    ("runs",),  # orchestration
    ("demo", "cli"),
)


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported_modules(path: Path, known: set[str]) -> set[str]:
    """The package modules ``path`` imports (``from pkg import sub`` counts as ``pkg.sub``)."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            found.update(f"{base}.{alias.name}" if f"{base}.{alias.name}" in known else base
                         for alias in node.names)
    return {module for module in found if module in known and module != name}


def import_graph() -> dict[str, set[str]]:
    paths = sorted(PACKAGE.rglob("*.py"))
    known = {module_name(path) for path in paths}
    return {module_name(path): imported_modules(path, known) for path in paths}


def layer_of(module: str) -> int | None:
    """The layer of a module, by its first name below the package (None: the package itself)."""
    parts = module.split(".")
    if len(parts) == 1:
        return None
    for rank, names in enumerate(LAYERS):
        if parts[1] in names:
            return rank
    raise AssertionError(f"{module} is in no layer of tests/test_layers.py; add it to LAYERS")


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for other in sorted(graph[node]):
            if other not in index:
                visit(other)
                low[node] = min(low[node], low[other])
            elif other in on_stack:
                low[node] = min(low[node], index[other])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_every_module_has_a_layer():
    for module in import_graph():
        layer_of(module)  # raises for a module no layer names


def test_the_import_graph_has_no_cycle():
    found = cycles(import_graph())
    assert not found, "\n".join(" <-> ".join(cycle) for cycle in found)


def test_imports_point_down_the_layers():
    upward = []
    for module, imports in import_graph().items():
        rank = layer_of(module)
        for other in imports:
            other_rank = layer_of(other)
            if other_rank is None:
                upward.append(f"{module} imports the package root (it registers nothing a submodule lacks)")
            elif rank is not None and other_rank > rank:
                upward.append(f"{module} (layer {rank}) imports {other} (layer {other_rank})")
    assert not upward, "\n".join(upward)


def test_the_checks_can_fail():
    """The cycle finder and the layer rule catch what they are meant to."""
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert layer_of("vltsafe_bench.core.margins") < layer_of("vltsafe_bench.runs.sweep")
