"""The package's layers import downward only, read from the source's import statements.

model -> dynamics -> observers, control -> stack -> sim -> live, viz -> cli.  Observers
and controllers never import each other.  Every module must be placed in a layer here:
a new module that is not fails this test until it is.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "aerialmanip"

# (layer rank, module prefixes): a module belongs to the first rank whose prefix matches.
LAYERS = (
    (0, ("errors", "params", "inputs", "cache", "jit", "frames", "lie", "trajectories", "timelines", "validation", "urdf")),
    (1, ("model",)),
    (2, ("dynamics", "native", "robot", "newton_euler", "sensing")),
    (3, ("observers", "control", "actuation")),
    (4, ("stack",)),
    (5, ("sim", "scenarios", "world")),
    (6, ("live", "viz", "plots", "sweep", "runner", "export")),
    (7, ("console", "cli", "cli_input")),  # the console is a front end over live and viz, as the command line is
)
NEVER = {("observers", "control"), ("control", "observers")}


def _modules():
    for path in sorted(ROOT.rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        yield ".".join(parts), path


def _rank(module: str) -> int | None:
    for rank, prefixes in LAYERS:
        if any(module == p or module.startswith(p + ".") for p in prefixes):
            return rank
    return None


def _imports(module: str, path: Path, source: str | None = None):
    """Package-internal modules imported by ``module`` (relative or absolute)."""
    package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
    for node in ast.walk(ast.parse(path.read_text() if source is None else source)):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)] if node.level > 1 else package
                if node.module:
                    yield ".".join(base + [node.module])
                else:
                    for alias in node.names:
                        yield ".".join(base + [alias.name])
            elif node.module and node.module.startswith("aerialmanip."):
                yield node.module[len("aerialmanip."):]
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("aerialmanip."):
                    yield alias.name[len("aerialmanip."):]


MODULES = dict(_modules())


def test_every_module_has_a_layer():
    unplaced = [module for module in MODULES if module and _rank(module) is None]
    assert not unplaced, f"place these modules in tests/test_layers.py LAYERS: {unplaced}"


def _violations(module: str, path: Path, source: str | None = None) -> list[str]:
    rank, found = _rank(module), []
    for target in _imports(module, path, source):
        target_rank = _rank(target)
        if target_rank is None or rank is None:
            continue  # the package root (__version__) and names re-exported there
        if target_rank > rank:
            found.append(f"{module} (layer {rank}) imports {target} (layer {target_rank})")
        if (module.split(".")[0], target.split(".")[0]) in NEVER:
            found.append(f"{module} imports {target}: observers and controllers stay apart")
    return found


@pytest.mark.parametrize("module", [m for m in MODULES if m])
def test_a_module_imports_only_its_own_layer_or_below(module):
    assert not _violations(module, MODULES[module])


@pytest.mark.parametrize("module, source", [
    ("observers", "from .control import thesis"),
    ("control.se3", "from ..observers import ForceObserver"),
    ("dynamics", "from .sim.simulator import Simulator"),
    ("stack.compiled", "import aerialmanip.cli"),
])
def test_the_checker_sees_a_violation(module, source):
    path = ROOT / (module.replace(".", "/") + ".py")
    assert _violations(module, path, source)


def _graph(sources: dict | None = None) -> dict[str, set[str]]:
    """module -> the package modules it imports (function-level imports included), resolved to
    modules that exist (``from . import x`` of a package names the submodule)."""
    graph = {}
    for module, path in MODULES.items():
        if not module:
            continue
        source = None if sources is None else sources.get(module)
        targets = set()
        for target in _imports(module, path, source):
            while target and target not in MODULES:
                target = target.rpartition(".")[0]  # a name imported from a module
            if target and target != module:
                targets.add(target)
        graph[module] = targets
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The import cycles of ``graph``: its strongly connected components of more than one
    module (Tarjan), each sorted.  A package's __init__ importing its own submodules is not
    a cycle of the code's layering, so edges from a submodule to its own package are left out."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def edges(module):
        return [t for t in graph.get(module, ()) if not module.startswith(t + ".")]

    def visit(module):
        index[module] = low[module] = len(index)
        stack.append(module)
        on_stack.add(module)
        for target in edges(module):
            if target not in index:
                visit(target)
                low[module] = min(low[module], low[target])
            elif target in on_stack:
                low[module] = min(low[module], index[target])
        if low[module] == index[module]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == module:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for module in sorted(graph):
        if module not in index:
            visit(module)
    return found


def test_no_import_cycle_inside_the_package_even_through_function_level_imports():
    assert _cycles(_graph()) == []


@pytest.mark.parametrize("module, source", [
    ("trajectories", "from .timelines import profile_from_dict\n"),
    ("stack.stacks", "def make():\n    from .compiled import CompiledStack\n"),
])
def test_the_cycle_checker_sees_a_planted_cycle(module, source):
    original = MODULES[module].read_text()
    assert _cycles(_graph({module: original + "\n" + source}))
