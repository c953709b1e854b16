"""The import graph of the package is layered and has no circles.

Layers, from the bottom: ``common``, then ``envs`` (the model and its faces), then the algorithms and the
training tools, then the experiments and the other tools built on them, then the command line. A module
imports from its own layer or the ones below, never from above, and no set of modules imports itself in a
circle. Imports inside functions count (they run); imports for type checkers only (``if TYPE_CHECKING:``) and
the package's lazy ``__init__`` do not.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).parent.parent
TOOLS = ("sb3_wildfire.experiments", "sb3_wildfire.tune", "sb3_wildfire.bench", "sb3_wildfire.zoo")
#: the command line, and the ``python -m`` entry points that run it
CLI = ("sb3_wildfire.cli", "sb3_wildfire.__main__", "sb3_wildfire.bench.__main__")


def _modules() -> dict[str, Path]:
    modules = {}
    for folder, package in ((ROOT / "sb3_wildfire", "sb3_wildfire"), (ROOT / "callbacks", "sb3_wildfire.callbacks")):
        for path in folder.rglob("*.py"):
            parts = [part for part in path.relative_to(folder).with_suffix("").parts if part != "__init__"]
            modules[".".join([package, *parts])] = path
    return modules


def layer(module: str) -> int:
    """Return the layer of ``module``: 0 common, 1 envs, 2 algorithms and training, 3 experiments and tools, 4 CLI."""

    def within(prefixes: tuple[str, ...]) -> bool:
        return any(module == prefix or module.startswith(prefix + ".") for prefix in prefixes)

    if within(("sb3_wildfire.common",)):
        return 0
    if within(("sb3_wildfire.envs",)):
        return 1
    if within(CLI):
        return 4
    if within(TOOLS):
        return 3
    return 2


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _imports(tree: ast.AST, modules: dict[str, Path]) -> set[str]:
    found: set[str] = set()
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.If) and _is_type_checking(node):
            continue
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names if alias.name in modules}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            # `from package import module` imports the module (its package is the parent every submodule has);
            # `from module import name` imports the module
            submodules = {f"{node.module}.{alias.name}" for alias in node.names} & modules.keys()
            names_only = len(submodules) < len(node.names)
            found |= submodules | ({node.module} & modules.keys() if names_only else set())
        found |= _imports(node, modules)
    return found


def import_graph() -> dict[str, set[str]]:
    """Return, for every module of the package, the package modules it imports (the package itself left out)."""
    modules = _modules()
    graph = {}
    for name, path in modules.items():
        if name == "sb3_wildfire":
            continue  # the lazy __init__: its names load on first use
        graph[name] = _imports(ast.parse(path.read_text()), modules) - {name, "sb3_wildfire"}
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Return the strongly connected components of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    components: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        for target in sorted(graph.get(node, ())):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                components.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return components


def test_the_import_graph_has_no_circles():
    assert _cycles(import_graph()) == []


def test_no_module_imports_from_a_layer_above_its_own():
    upward = sorted(
        f"{module} (layer {layer(module)}) imports {target} (layer {layer(target)})"
        for module, targets in import_graph().items()
        for target in targets
        if layer(target) > layer(module)
    )
    assert upward == []


def test_the_checker_sees_a_circle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
