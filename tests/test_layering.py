"""The package's floors hold (README, "Where things live"): the ground floor (``vsgm_bench.core``)
imports nothing else of the project; each layer, imported alone in a fresh interpreter, loads
nothing of the layers above it; and no module imports, even inside a function, one that imports it
back (``if TYPE_CHECKING:`` imports, never executed, do not count)."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import vsgm_bench

ROOT = Path(__file__).resolve().parents[1]
PACKAGE_DIRS = {
    "vsgm_bench": ROOT / "vsgm_bench",
    "vsgm_bench.envs": ROOT / "envs",
    "vsgm_bench.tasks": ROOT / "tasks",
    "vsgm_bench.agents": ROOT / "agents",
}
"""The design card's top-level folders and the import paths they are installed as (pyproject)."""

ABOVE = {
    "vsgm_bench.envs": ("vsgm_bench.tasks", "vsgm_bench.agents", "vsgm_bench.evaluation", "vsgm_bench.data"),
    "vsgm_bench.tasks.env": ("vsgm_bench.agents", "vsgm_bench.evaluation", "vsgm_bench.data", "vsgm_bench.cli"),
    "vsgm_bench.agents": ("vsgm_bench.evaluation", "vsgm_bench.data", "vsgm_bench.results", "vsgm_bench.cli"),
    "vsgm_bench.evaluation.runner": ("vsgm_bench.data", "vsgm_bench.results", "vsgm_bench.bench", "vsgm_bench.cli"),
    "vsgm_bench.cli": ("vsgm_bench.tasks", "vsgm_bench.agents", "vsgm_bench.evaluation", "vsgm_bench.data"),
}
"""A layer, and the layers above it that importing it must not load (the CLI loads its layers only
inside its commands, so that ``vsgm-bench --help`` is quick)."""


def _modules() -> dict[str, Path]:
    modules = {}
    for package, folder in PACKAGE_DIRS.items():
        for path in folder.rglob("*.py"):
            parts = path.relative_to(folder).with_suffix("").parts
            if package == "vsgm_bench" and parts[0] in ("envs", "tasks", "agents", "assets"):
                continue
            name = ".".join((package, *parts[:-1])) if parts[-1] == "__init__" else ".".join((package, *parts))
            modules[name] = path
    return modules


def _executed_imports(node: ast.AST, modules: dict[str, Path]) -> set[str]:
    """The project modules that ``node``'s code imports, wherever the import statement is, except
    under ``if TYPE_CHECKING:``: ``from X import Y`` imports the module X.Y where there is one, else X."""
    if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
        return set().union(*(_executed_imports(child, modules) for child in node.orelse))
    if isinstance(node, ast.Import):
        return {alias.name for alias in node.names}
    if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
        return {f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in modules else node.module for a in node.names}
    return set().union(*(_executed_imports(child, modules) for child in ast.iter_child_nodes(node)))


def _import_graph() -> dict[str, set[str]]:
    modules = _modules()

    def owner(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph = {}
    for name, path in modules.items():
        imported = {owner(module) for module in _executed_imports(ast.parse(path.read_text()), modules)}
        graph[name] = imported - {None, name, "vsgm_bench"}
    return graph


def _loops(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    loops = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        for other in graph.get(node, ()):
            if other not in index:
                visit(other)
                low[node] = min(low[node], low[other])
            elif other in stack:
                low[node] = min(low[node], index[other])
        if low[node] == index[node]:
            component = []
            while (top := stack.pop()) != node:
                component.append(top)
            if component:
                loops.append(sorted([node, *component]))

    for node in graph:
        if node not in index:
            visit(node)
    return loops


def test_no_module_imports_one_that_imports_it_back():
    assert _loops(_import_graph()) == []


def test_the_loop_finder_finds_a_loop():
    assert _loops({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_the_ground_floor_imports_nothing_else_of_the_project():
    graph = _import_graph()
    core = [name for name in graph if name.startswith("vsgm_bench.core")]
    assert (
        core
        and {
            name: sorted(graph[name]) for name in core if any(not m.startswith("vsgm_bench.core") for m in graph[name])
        }
        == {}
    )


@pytest.mark.parametrize("layer", list(ABOVE))
def test_a_layer_imported_alone_loads_nothing_above_it(layer):
    code = f"import sys, {layer}; print('\\n'.join(sys.modules))"
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert layer in loaded
    assert [name for name in loaded if name.startswith(ABOVE[layer])] == []


def test_the_task_envs_are_registered_by_entry_point():
    from vsgm_bench.tasks.env import TASK_ENVS

    assert list(vsgm_bench.TASK_ENV_ENTRY_POINTS) == list(TASK_ENVS)
    for env_id, entry_point in vsgm_bench.TASK_ENV_ENTRY_POINTS.items():
        module, _, name = entry_point.partition(":")
        assert getattr(sys.modules[module], name) is TASK_ENVS[env_id]
