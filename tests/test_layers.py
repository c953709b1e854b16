"""The import graph of the package is layered and has no circles, and the tree is the layer diagram.

Every subpackage (and the few top-level modules) is placed in a layer by :data:`LAYERS`, with no default:
a module the table does not place fails :func:`test_every_module_is_placed_in_a_layer`.

- 0 ``common`` (and the package's ``__init__``, which imports only ``common``; its names load on first use)
- 1 ``envs`` (the model and every face: PettingZoo, Gymnasium, the VecEnvs, SuperSuit, TorchRL, BenchMARL),
  and ``wildfire_v0`` (PettingZoo's versioned module, which re-exports the PettingZoo face)
- 2 ``algos`` (the registry, presets, torch layers, MAPPO, ARS) and ``guidance``
- 3 ``evaluation`` (evaluate, baselines, planner, episodes)
- 4 ``runs`` (train, run folders, checkpoints, model files, shipped models) and ``callbacks``
  (``runs.train`` builds them; they write the run folder's files)
- 5 ``tune``, ``zoo``, ``experiments``, ``bench``
- 6 ``cli`` and the ``python -m`` entry points (``sb3_wildfire.__main__``, ``bench.__main__``, ``zoo.__main__``)

A module imports from its own layer or the ones below, never from above, and no set of modules imports itself
in a circle. Imports inside functions count (they run), and so do ``importlib.import_module("...")`` calls with
a literal path; imports for type checkers only (``if TYPE_CHECKING:``) do not. A ``from package import name``
counts the module that serves ``name`` when the package serves it lazily: the ``lazy_getattr`` tables of the
packages' ``__init__`` and :data:`sb3_wildfire.common.compat.MOVED_NAMES`. An old module path of
:data:`sb3_wildfire.common.compat.MOVED_MODULES` counts as the module it moved to.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

from sb3_wildfire.common.compat import MOVED_MODULES, MOVED_NAMES

ROOT = Path(__file__).parent.parent

#: The layer of every subpackage and top-level module; the longest matching prefix wins.
LAYERS: dict[str, int] = {
    "sb3_wildfire": 0,  # the package's __init__ only (a prefix of nothing: see layer())
    "sb3_wildfire.common": 0,
    "sb3_wildfire.envs": 1,
    "sb3_wildfire.wildfire_v0": 1,
    "sb3_wildfire.algos": 2,
    "sb3_wildfire.guidance": 2,
    "sb3_wildfire.evaluation": 3,
    "sb3_wildfire.runs": 4,
    "sb3_wildfire.callbacks": 4,
    "sb3_wildfire.tune": 5,
    "sb3_wildfire.zoo": 5,
    "sb3_wildfire.experiments": 5,
    "sb3_wildfire.bench": 5,
    "sb3_wildfire.cli": 6,
    "sb3_wildfire.__main__": 6,
    "sb3_wildfire.bench.__main__": 6,
    "sb3_wildfire.zoo.__main__": 6,
}

#: What a function-level import of our own modules may defer: these libraries, loaded by the imported module.
HEAVY = frozenset(
    {
        "torch", "stable_baselines3", "sb3_contrib", "optuna", "matplotlib", "supersuit", "torchrl", "tensordict",
        "benchmarl", "rl_zoo3", "moviepy", "PIL", "imageio", "imageio_ffmpeg", "huggingface_sb3",
    }
)  # fmt: skip


def _modules() -> dict[str, Path]:
    modules = {}
    for folder, package in ((ROOT / "sb3_wildfire", "sb3_wildfire"), (ROOT / "callbacks", "sb3_wildfire.callbacks")):
        for path in folder.rglob("*.py"):
            parts = [part for part in path.relative_to(folder).with_suffix("").parts if part != "__init__"]
            modules[".".join([package, *parts])] = path
    return modules


def layer(module: str) -> int:
    """Return the layer of ``module`` (see the module docstring); ``KeyError`` for a module no entry places."""
    module = MOVED_MODULES[module].new if module in MOVED_MODULES else module
    if module == "sb3_wildfire":
        return LAYERS[module]
    matches = [prefix for prefix in LAYERS if prefix != "sb3_wildfire" and (module + ".").startswith(prefix + ".")]
    if not matches:
        raise KeyError(f"{module} is in no layer: add its subpackage to LAYERS")
    return LAYERS[max(matches, key=len)]


def _is_type_checking(node: ast.If) -> bool:
    test = node.test
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _lazy_tables(modules: dict[str, Path]) -> dict[str, dict[str, str]]:
    """Return, for every package with a lazy ``__getattr__``, the module that serves each lazy name."""
    tables: dict[str, dict[str, str]] = {package: dict(names) for package, names in MOVED_NAMES.items()}
    for name, path in modules.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if (
                isinstance(node, ast.Call)
                and getattr(node.func, "id", None) == "lazy_getattr"
                and len(node.args) == 2
                and isinstance(node.args[1], ast.Dict)
            ):
                table = {
                    ast.literal_eval(key): ast.literal_eval(value)
                    for key, value in zip(node.args[1].keys, node.args[1].values, strict=True)
                }
                tables.setdefault(name, {}).update(table)
    return tables


def _string_import(node: ast.AST) -> str | None:
    """Return the module of an ``importlib.import_module("sb3_wildfire...")`` call, or ``None``."""
    if not isinstance(node, ast.Call) or not node.args or not isinstance(node.args[0], ast.Constant):
        return None
    func = node.func
    name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
    target = node.args[0].value
    if name == "import_module" and isinstance(target, str) and target.startswith("sb3_wildfire"):
        return target
    return None


class _Imports:
    """The package modules a module imports, each marked as imported at the top or inside a function."""

    def __init__(self, modules: dict[str, Path], lazy: dict[str, dict[str, str]]) -> None:
        self.modules = {*modules, *MOVED_MODULES}
        self.lazy = lazy

    def targets(self, node: ast.AST) -> set[str]:
        if isinstance(node, ast.Import):
            return {alias.name for alias in node.names if alias.name in self.modules}
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module not in self.modules:
                return set()
            found = set()
            for alias in node.names:
                submodule = f"{node.module}.{alias.name}"
                if submodule in self.modules:
                    found.add(submodule)
                elif alias.name in self.lazy.get(node.module, {}):
                    found.add(self.lazy[node.module][alias.name])  # the module that serves it
                    if node.module != "sb3_wildfire":
                        found.add(node.module)
                else:
                    found.add(node.module)
            return found
        target = _string_import(node)
        return {target} if target in self.modules else set()

    def walk(self, tree: ast.AST, in_function: bool = False) -> list[tuple[str, bool]]:
        found: list[tuple[str, bool]] = []
        for node in ast.iter_child_nodes(tree):
            if isinstance(node, ast.If) and _is_type_checking(node):
                continue
            found += [(target, in_function) for target in self.targets(node)]
            nested = in_function or isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            found += self.walk(node, nested)
        return found


def _imports_of(modules: dict[str, Path]) -> dict[str, list[tuple[str, bool]]]:
    imports = _Imports(modules, _lazy_tables(modules))
    return {name: imports.walk(ast.parse(path.read_text())) for name, path in modules.items()}


def import_graph() -> dict[str, set[str]]:
    """Return, for every module of the package (and every old path), the package modules it imports."""
    modules = _modules()
    graph = {name: {target for target, _ in found} - {name, "sb3_wildfire"} for name, found in _imports_of(modules).items()}
    for old, moved in MOVED_MODULES.items():  # an old path imports where its names live now
        graph[old] = {moved.new, *(module for module, _ in moved.renamed.values())} - {old}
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


def test_every_module_is_placed_in_a_layer():
    unplaced = []
    for module in _modules():
        try:
            layer(module)
        except KeyError as error:
            unplaced.append(str(error))
    assert unplaced == []


def test_every_old_path_is_placed_where_it_moved():
    assert all(isinstance(layer(old), int) for old in MOVED_MODULES)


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


def test_no_module_imports_a_private_name_of_another():
    """A name used by other modules is public (no ``_``): ``from sb3_wildfire.x import _helper`` is refused."""
    private = sorted(
        f"{module} imports {node.module or '.'}.{alias.name}"
        for module, path in _modules().items()
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, ast.ImportFrom) and (node.level > 0 or (node.module or "").startswith("sb3_wildfire"))
        for alias in node.names
        if alias.name.startswith("_") and not alias.name.startswith("__")
    )
    assert private == []


def test_the_checker_sees_a_circle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_the_checker_follows_string_and_lazy_imports():
    modules = {"sb3_wildfire.x": Path(), "sb3_wildfire.y": Path(), "sb3_wildfire.z": Path()}
    imports = _Imports(modules, {"sb3_wildfire.y": {"Thing": "sb3_wildfire.z"}})
    tree = ast.parse(
        "import importlib\ndef f():\n    importlib.import_module('sb3_wildfire.x')\nfrom sb3_wildfire.y import Thing\n"
    )
    assert sorted(imports.walk(tree)) == [("sb3_wildfire.x", True), ("sb3_wildfire.y", False), ("sb3_wildfire.z", False)]


def test_an_unplaced_module_is_refused():
    LAYERS.pop("sb3_wildfire.tune")
    try:
        try:
            layer("sb3_wildfire.tune.study")
        except KeyError:
            return
        raise AssertionError("a module outside every layer was placed")
    finally:
        LAYERS["sb3_wildfire.tune"] = 5


# ------------------------------------------------------------------ imports inside functions
def _import_time_nodes(tree: ast.AST) -> list[ast.AST]:
    """Return the statements that run when the module is imported: all but function bodies and ``if TYPE_CHECKING:``."""
    found: list[ast.AST] = []
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)) or (
            isinstance(node, ast.If) and _is_type_checking(node)
        ):
            continue
        found += [node, *_import_time_nodes(node)]
    return found


def _heavy_closure(modules: dict[str, Path]) -> dict[str, bool]:
    """Return, for every package module, whether importing it loads one of :data:`HEAVY` (at import time)."""
    direct: dict[str, set[str]] = {}
    loads_heavy: dict[str, bool] = {}
    ours = _imports_of(modules)
    for name, path in modules.items():
        tree = ast.parse(path.read_text())
        heavy = False
        for node in _import_time_nodes(tree):  # a `try: import torch` at the top loads torch too
            if isinstance(node, ast.Import):
                heavy |= any(alias.name.split(".")[0] in HEAVY for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                heavy |= node.module.split(".")[0] in HEAVY
        loads_heavy[name] = heavy
        direct[name] = {target for target, in_function in ours[name] if not in_function}
        parent = name.rpartition(".")[0]
        if parent in modules:  # importing a module runs its package's __init__ first
            direct[name].add(parent)
    for old, moved in MOVED_MODULES.items():
        direct[old] = {moved.new}
        loads_heavy[old] = False

    def heavy(name: str) -> bool:
        """Say whether a module that loads something heavy is reachable from ``name`` (a walk of the graph, once)."""
        seen, todo = {name}, [name]
        while todo:
            current = todo.pop()
            if loads_heavy.get(current):
                return True
            fresh = direct.get(current, set()) - seen
            seen |= fresh
            todo.extend(fresh)
        return False

    return {name: heavy(name) for name in direct}


def light_function_level_imports() -> list[str]:
    """Return the function-level imports of our own modules that defer nothing heavy (``module -> target``)."""
    modules = _modules()
    heavy = _heavy_closure(modules)
    return sorted(
        {
            f"{module} -> {target}"
            for module, found in _imports_of(modules).items()
            for target, in_function in found
            if in_function and target != "sb3_wildfire" and not heavy.get(target, False)
        }
    )


#: Function-level imports of modules that load nothing heavy (``module -> target``), each breaking a circle of
#: imports at the top: none. Every import of our modules inside a function defers torch, SB3, optuna,
#: matplotlib or an optional extra; add one here only with the circle it breaks.
LIGHT_FUNCTION_LEVEL_IMPORTS: frozenset[str] = frozenset()


def test_function_level_imports_of_our_modules_defer_something_heavy():
    found = set(light_function_level_imports())
    new = sorted(found - LIGHT_FUNCTION_LEVEL_IMPORTS)
    assert new == [], "import these at the top of the file (they load nothing heavy), or say why not here"


if __name__ == "__main__":  # python tests/test_layers.py: print the function-level imports that defer nothing heavy
    sys.path.insert(0, str(ROOT))
    print("\n".join(light_function_level_imports()))
