"""Every module imports, and the project's modules import one another without
cycles, in the direction the house style gives (``oiio_plugins`` over
``reshadow`` and ``segmentation``; ``segmentation`` over ``reshadow``'s
public modules).

The graph has an edge from module A to module B for every ``import`` and
``from ... import`` of B written anywhere in A: at module level and inside
functions alike (a function-level import only puts the cycle off until the
first call). Relative imports are resolved against A's package; ``from P
import name`` is an edge to ``P.name`` when that is one of the project's
modules, to the module that a package's lazy table (``_LAZY`` in its
``__init__``) names for `name`, else to ``P``. A package is not an edge of
its own submodules (Python imports ``P/__init__.py`` first, but a submodule
that ``P`` imports is then found in ``sys.modules``).
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("reshadow", "oiio_plugins", "segmentation")


def _modules() -> dict[str, Path]:
    """Module name -> source file, for every module of the packages."""
    found = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            found[".".join(parts)] = path
    return found


def _lazy_names(path: Path) -> dict[str, str]:
    """A package's lazy attributes: name -> module (its ``_LAZY`` table)."""
    for node in ast.parse(path.read_text(), str(path)).body:
        if (
            isinstance(node, ast.Assign)
            and any(isinstance(t, ast.Name) and t.id == "_LAZY" for t in node.targets)
            and isinstance(node.value, ast.Dict)
        ):
            return ast.literal_eval(node.value)
    return {}


def _imported(name: str, path: Path, modules: dict[str, Path], lazy) -> set[str]:
    """The project's modules that module `name` imports (anywhere in it)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    targets = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                base = ".".join(base + ([node.module] if node.module else []))
            else:
                base = node.module
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                if sub in modules:
                    targets.add(sub)
                else:
                    targets.add(lazy.get(base, {}).get(alias.name, base))
    edges = set()
    for target in targets:
        # `import a.b.c` names a.b.c; an unknown tail is an attribute
        while target and target not in modules:
            target = target.rpartition(".")[0]
        if target and target != name:
            edges.add(target)
    return edges


def import_graph() -> dict[str, set[str]]:
    """Module -> the project's modules it imports."""
    modules = _modules()
    lazy = {
        name: _lazy_names(path)
        for name, path in modules.items()
        if path.name == "__init__.py"
    }
    return {
        name: _imported(name, path, modules, lazy) for name, path in modules.items()
    }


def _components(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []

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
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _cycle(graph: dict[str, set[str]], component: list[str]) -> list[str]:
    """One cycle through the first module of `component`: [a, b, ..., a]."""
    members = set(component)
    start = component[0]
    paths = {start: [start]}
    queue = [start]
    while queue:  # breadth first: the shortest way back to `start`
        v = queue.pop(0)
        for w in sorted(graph[v] & members):
            if w == start:
                return paths[v] + [start]
            if w not in paths:
                paths[w] = paths[v] + [w]
                queue.append(w)
    raise AssertionError(f"no cycle in {component}")  # a component always has one


@pytest.mark.parametrize("name", sorted(_modules()))
def test_every_module_imports(name):
    importlib.import_module(name)


def test_no_import_cycles():
    graph = import_graph()
    cycles = [_cycle(graph, c) for c in _components(graph)]
    assert not cycles, "import cycles:\n" + "\n".join(" -> ".join(c) for c in cycles)


def test_segmentation_uses_public_reshadow_names_only():
    graph = import_graph()
    private = sorted(
        (a, b)
        for a, targets in graph.items()
        if a.split(".")[0] == "segmentation"
        for b in targets
        if b.split(".")[0] == "reshadow"
        and any(p.startswith("_") for p in b.split("."))
    )
    assert not private, f"segmentation imports private reshadow modules: {private}"


def test_the_core_does_not_import_the_command_line():
    graph = import_graph()
    up = sorted(
        (a, b)
        for a, targets in graph.items()
        if a.split(".")[0] in ("reshadow", "segmentation")
        for b in targets
        if b.split(".")[0] == "oiio_plugins"
    )
    assert not up, f"core modules import oiio_plugins: {up}"


def test_surface_reconstruction_does_not_import_segmentation():
    graph = import_graph()
    surface = [m for m in graph if m.split(".")[:2] == ["reshadow", "surface"]]
    assert surface
    assert not {m for s in surface for m in graph[s] if m.startswith("segmentation")}


def test_the_graph_sees_function_level_relative_and_lazy_imports():
    graph = import_graph()
    # module level, relative: `from ..camera import Camera` in reshadow.io.read
    assert "reshadow.camera" in graph["reshadow.io.read"]
    # function level: `from .cli import main` inside oiio_plugins.main()
    assert "oiio_plugins.cli" in graph["oiio_plugins"]
    # `from package import module` names the module
    assert "reshadow.frames" in graph["oiio_plugins._checks"]
    # a lazy name of a package: `from segmentation import segment_depth`
    assert "segmentation.regions" in graph["segmentation.completion"]


def test_a_cycle_is_found_and_printed():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"e"}}
    assert _components(graph) == [["a", "b", "c"]]
    assert _cycle(graph, ["a", "b", "c"]) == ["a", "b", "c", "a"]
